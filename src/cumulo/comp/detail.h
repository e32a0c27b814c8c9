/// @file detail.h
/// @brief Private to src/cumulo/comp: our images to and from OIIO's
///        ImageBuf (flat and deep), checked ImageBufAlgo calls, canonical
///        deep channels in a chosen order, and small string helpers.
#pragma once
#include "cumulo/io/deep.h"
#include "cumulo/io/image.h"

#include <OpenImageIO/imagebuf.h>

#include <cstddef>
#include <string>
#include <vector>

namespace OIIO = OIIO_NAMESPACE;

namespace cumulo::comp::detail {

std::string join(const std::vector<std::string>& v, const char* sep = ", ");
int index_of(const std::vector<std::string>& names, const std::string& n);

/// @a buf, or Error("<what> failed: <OIIO's message>"): ImageBufAlgo
/// results carry their error in the buffer.
OIIO::ImageBuf checked(OIIO::ImageBuf buf, const char* what);

/// ImageBufAlgo::channels of @a src, checked.
OIIO::ImageBuf renamed(const OIIO::ImageBuf& src, std::vector<int> order, std::vector<std::string> names,
                       std::vector<float> values = {});

/// InputError naming @a what unless @a img's data is width × height ×
/// channels values (and it has a channel).
void check_layout(const io::Image& img, const char* what);

/// A float ImageBuf of @a img (origin 0, data window = display window).
OIIO::ImageBuf to_buf(const io::Image& img);
/// The pixels of @a buf over its data window, float.
io::Image to_image(const OIIO::ImageBuf& buf);

/// A deep float ImageBuf (origin 0, data window = display window) holding
/// @a d; @a d must start R, G, B, A, Z (OIIO's alpha and Z channels).
OIIO::ImageBuf to_deep_buf(const io::DeepImage& d);
/// The samples of a deep ImageBuf over its data window, as they are.
io::DeepImage from_deep_buf(const OIIO::ImageBuf& buf);

/// The canonical channel names of @a names: R, G, B, A, Z, ZBack, then the
/// others in order. @throw InputError no A or no Z
std::vector<std::string> canonical_channels(const std::vector<std::string>& names);

/// tidy() with the channels in @a order (canonical_channels of a set equal
/// to @a image's, e.g. the first input's order in a merge).
io::DeepImage tidy_as(io::DeepImage image, const std::vector<std::string>& order, std::size_t* untidy_pixels);

/// True when @a image has the channels @a order and tidy samples (checking
/// its offsets and depths as tidy() does, with its errors).
bool is_canonical(const io::DeepImage& image, const std::vector<std::string>& order);

/// @a image itself when it is canonical in @a order, else tidy_as(@a image,
/// @a order) kept in @a storage: an operation's input without a copy when
/// it needs none.
const io::DeepImage& canonical_in(const io::DeepImage& image, const std::vector<std::string>& order,
                                  io::DeepImage& storage);

} // namespace cumulo::comp::detail
