// GLB reader (tinygltf plus telemesh's accessor checks) on arbitrary bytes: a decoded mesh must
// validate.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/gltf.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto r = telemesh::io::DecodeGlb({data, size});
  if (r && !r->mesh.Validate()) __builtin_trap();
  return 0;
}
