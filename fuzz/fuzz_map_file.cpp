// Map files (fusion/map_file.hpp) read from arbitrary bytes.
#include <cstddef>
#include <cstdint>
#include <cstdio>

#include "telemesh/fusion/map_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  std::FILE* f = fmemopen(const_cast<std::uint8_t*>(data), size, "rb");
  if (f == nullptr) return 0;
  (void)telemesh::fusion::ReadMap(f, "fuzz", {});
  std::fclose(f);
  return 0;
}
