// PCD decoder (ascii, binary, LZF binary_compressed) on arbitrary bytes; a decoded cloud must
// re-encode.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/pcd.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto r = telemesh::io::DecodePcd({data, size});
  if (r) (void)telemesh::io::EncodePcd(*r, telemesh::io::PcdEncoding::kBinaryCompressed);
  return 0;
}
