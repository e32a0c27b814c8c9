/// @file oiio_message.h
/// @brief Private: an OpenImageIO error as one line of text, for the
///        errors of image_io.cpp and of src/cumulo/comp/ (the CLI prints one line).
#pragma once
#include <OpenImageIO/imageio.h>

#include <string>

namespace cumulo::io::detail {

/// @a msg (an object's geterror()), else OIIO's global error, never empty,
/// newlines turned into spaces (OIIO sometimes ends its messages with one).
inline std::string oiio_message(std::string msg)
{
    if (msg.empty()) msg = OIIO::geterror();
    if (msg.empty()) msg = "unknown OpenImageIO error";
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == '\r')) msg.pop_back();
    for (char& c : msg)
        if (c == '\n' || c == '\r') c = ' ';
    return msg;
}

} // namespace cumulo::io::detail
