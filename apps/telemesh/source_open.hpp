// Opening a source from the command line: a sim:// URL (the simulator) or anything io::OpenSource
// reads.
#pragma once

#include <memory>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/sim/sim_source.hpp"

namespace telemesh::app {

// `format` forces io's format detection ("" = detect); it does not apply to sim:// URLs.
inline Expected<std::unique_ptr<FrameSource>> OpenAnySource(const std::string& spec,
                                                            const std::string& format,
                                                            const Parallel& pool) {
  if (spec.rfind("sim://", 0) == 0) return sim::OpenSimSource(spec, pool);
  io::SourceOptions so;
  so.format = format;
  return io::OpenSource(spec, so);
}

}  // namespace telemesh::app
