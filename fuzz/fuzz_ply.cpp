// PLY decoder on arbitrary bytes: must return a value or an Error, never crash, leak or allocate
// absurdly.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/ply.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto r = telemesh::io::DecodePly({data, size});
  if (r) (void)r->mesh.Validate();
  return 0;
}
