// Every command that reads frames opens them here: sim:// URLs go to the simulator, anything else
// to io::OpenSource's format detection.
#pragma once

#include <memory>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::app {

Expected<std::unique_ptr<FrameSource>> OpenAnySource(const std::string& spec, const Parallel& pool);
// A sim:// URL (its world is z-up; datasets come in camera-style frames, y down).
bool IsSimSource(const std::string& spec);

}  // namespace telemesh::app
