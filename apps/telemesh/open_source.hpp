// Every command that reads frames opens them here: sim:// URLs go to the simulator, anything else
// to io::OpenSource's format detection (with `options`: a forced format, colour or not, ...).
#pragma once

#include <memory>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::app {

// `options` does not apply to sim:// URLs.
Expected<std::unique_ptr<FrameSource>> OpenAnySource(const std::string& spec, const Parallel& pool,
                                                     const io::SourceOptions& options = {});
// A sim:// URL (its world is z-up; datasets come in camera-style frames, y down).
bool IsSimSource(const std::string& spec);

}  // namespace telemesh::app
