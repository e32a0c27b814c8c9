#include "cumulo/error.h"

namespace cumulo {

std::string file_message(const std::string& path, const std::string& message) { return path + ": " + message; }

} // namespace cumulo
