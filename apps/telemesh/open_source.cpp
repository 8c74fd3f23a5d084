#include "open_source.hpp"

#include "telemesh/sim/sim_source.hpp"

namespace telemesh::app {

bool IsSimSource(const std::string& spec) { return spec.rfind("sim://", 0) == 0; }

Expected<std::unique_ptr<FrameSource>> OpenAnySource(const std::string& spec, const Parallel& pool,
                                                     const io::SourceOptions& options) {
  if (IsSimSource(spec)) return sim::OpenSimSource(spec, pool);
  return io::OpenSource(spec, options);
}

}  // namespace telemesh::app
