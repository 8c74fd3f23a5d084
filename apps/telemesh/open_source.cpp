#include "open_source.hpp"

#include "telemesh/io/source.hpp"
#include "telemesh/sim/sim_source.hpp"

namespace telemesh::app {

bool IsSimSource(const std::string& spec) { return spec.rfind("sim://", 0) == 0; }

Expected<std::unique_ptr<FrameSource>> OpenAnySource(const std::string& spec,
                                                     const Parallel& pool) {
  if (IsSimSource(spec)) return sim::OpenSimSource(spec, pool);
  return io::OpenSource(spec);
}

}  // namespace telemesh::app
