// `telemesh bench SUITE`: the suites and the report live in the harness stage
// (src/telemesh/harness/); this is what the suites still built in apps/ (bench_fusion.cpp) use.
#pragma once

#include <string>

#include "telemesh/harness/report.hpp"
#include "telemesh/harness/suite.hpp"

namespace telemesh::app {

using BenchOptions = harness::SuiteOptions;
using harness::BenchRecord;
using harness::BenchReport;
using harness::PeakRssMb;
using harness::RunCapture;
using harness::SampleStats;
using harness::Summarize;

// The source tree this binary was built from (for the peer runners in bench/peers/).
std::string SourceDir();

// `bench fusion` (bench_fusion.cpp). Returns an exit code.
int RunBenchFusion(const BenchOptions& options, BenchReport& report);

}  // namespace telemesh::app
