// `handeye-bench`: the accuracy sweeps and the update timing, against OpenCV (Debian's 4.6 in
// process, the current PyPI release through scripts/peer_opencv.py) and ViSP. Prints a
// markdown report on stdout and draws a PNG figure.

#include "bench_command.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "bench_accuracy.h"
#include "bench_plot.h"
#include "bench_render.h"
#include "bench_tracking.h"
#include "bench_report.h"
#include "bench_timing.h"
#include "bench_workers.h"
#include "commands.h"
#include "handeye/io/atomic_file.h"

namespace handeye::app {
namespace {

constexpr int kDefaultTrials = 200;
constexpr int kQuickTrials = 20;

struct BenchArgs {
  int trials = kDefaultTrials;
  uint64_t seed = 1;
  std::string plot = "bench.png";
  std::string markdown;
  std::string pypi_python;
  std::string pypi_script;
  bool quick = false;
  /// `--render`: time the synthetic-scene renderer instead (bench_render.h).
  bool render = false;
  /// `--tracking`: time and check the targetless point tracking instead (bench_tracking.h).
  bool tracking = false;
  int pace_ms = 0;  ///< with --tracking (TrackingBenchOptions::pace_ms)
  int drop_every = 0;  ///< with --tracking (TrackingBenchOptions::drop_every)
  RenderBenchOptions render_options;
  /// Internal: `--visp-worker IN OUT` runs one ViSP worker process (see VispWorkers).
  std::vector<std::string> visp_worker;
};

// The directory of the running executable, empty when /proc/self/exe cannot be read.
std::string ExecutableDir() {
  std::vector<char> buffer(4096);
  const ssize_t n = readlink("/proc/self/exe", buffer.data(), buffer.size() - 1);
  if (n <= 0) return std::string();
  return std::filesystem::path(std::string(buffer.data(), static_cast<size_t>(n)))
      .parent_path()
      .string();
}

// The harness script beside the executable (CMake copies scripts/peer_opencv.py there).
std::string DefaultPypiScript() {
  const std::string dir = ExecutableDir();
  return dir.empty() ? std::string("peer_opencv.py") : dir + "/peer_opencv.py";
}

// A directory that must exist for `path` to be written; empty when that is the current one.
std::string ParentOf(const std::string& path) {
  return std::filesystem::path(path).parent_path().string();
}

// Bad output paths, all of them, before any work is done.
std::vector<std::string> CheckOutputs(const BenchArgs& args) {
  std::vector<std::string> problems;
  for (const auto& [option, path] : {std::pair<std::string, std::string>{"--plot", args.plot},
                                     {"--markdown", args.markdown}}) {
    if (path.empty()) continue;
    const std::string parent = ParentOf(path);
    std::error_code error;
    if (!parent.empty() && !std::filesystem::is_directory(parent, error)) {
      problems.push_back(option + " " + path + ": directory '" + parent + "' does not exist");
    }
    if (std::filesystem::is_directory(path, error)) {
      problems.push_back(option + " " + path + ": is a directory");
    }
  }
  if (!args.pypi_python.empty()) {
    std::error_code error;
    if (!std::filesystem::exists(args.pypi_python, error)) {
      problems.push_back("--pypi-python " + args.pypi_python + ": no such file");
    }
    if (!std::filesystem::exists(args.pypi_script, error)) {
      problems.push_back("--pypi-script " + args.pypi_script + ": no such file");
    }
  }
  return problems;
}

std::string CommandLine(const BenchArgs& args) {
  std::ostringstream os;
  os << "handeye-bench";
  if (args.quick) os << " --quick";
  os << " --trials " << args.trials << " --seed " << args.seed << " --plot " << args.plot;
  if (!args.markdown.empty()) os << " --markdown " << args.markdown;
  if (!args.pypi_python.empty()) os << " --pypi-python " << args.pypi_python;
  return os.str();
}

// The three load averages of /proc/loadavg, empty when it cannot be read.
std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string one, five, fifteen;
  if (!(in >> one >> five >> fifteen)) return std::string();
  return one + ", " + five + ", " + fifteen;
}

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The distinct scenarios of the three sweeps and the sweeps over them; the protocol scenario
// (s = 45, n = 10, x1) is in all three and computed once.
void DefineSweeps(BenchRun* run, std::vector<BenchScenario>* scenarios) {
  std::map<std::tuple<double, int, double>, int> index;
  auto add = [&](double spread, int stations, double noise) {
    const auto key = std::make_tuple(spread, stations, noise);
    const auto found = index.find(key);
    if (found != index.end()) return found->second;
    const int k = static_cast<int>(scenarios->size());
    scenarios->push_back(MakeBenchScenario(spread, stations, noise));
    index.emplace(key, k);
    return k;
  };
  const BenchScenario protocol = MakeBenchScenario(45.0, 10, 1.0);
  run->protocol_scenario = add(protocol.spread_deg, protocol.stations, protocol.noise_scale);
  BenchSweep spread{"rotation spread", "s (deg), gripper angle U(s/9, s)", {}, {}};
  for (const double s : {2.0, 5.0, 10.0, 20.0, 45.0, 90.0}) {
    spread.values.push_back(s);
    spread.scenarios.push_back(add(s, protocol.stations, protocol.noise_scale));
  }
  BenchSweep count{"station count", "stations n (all pairs)", {}, {}};
  for (const int n : {3, 5, 10, 20, 30, 100}) {
    count.values.push_back(n);
    count.scenarios.push_back(add(protocol.spread_deg, n, protocol.noise_scale));
  }
  BenchSweep noise{"noise", "noise scale (x protocol sigmas)", {}, {}};
  for (const double k : {0.25, 0.5, 1.0, 2.0, 4.0}) {
    noise.values.push_back(k);
    noise.scenarios.push_back(add(protocol.spread_deg, protocol.stations, k));
  }
  run->sweeps = {spread, count, noise};
}

int RunRenderBenchCommand(const BenchArgs& args) {
  RenderBenchOptions options = args.render_options;
  options.seed = args.seed;
  if (args.quick) options.frames = std::min(options.frames, 30);
  try {
    options.Validate();
  } catch (const std::invalid_argument& e) {
    std::cerr << "handeye-bench --render: " << e.what() << "\n";
    return kExitBadInput;
  }
  const RenderBenchResult result = RunRenderBench(options);
  std::cout << FormatRenderBench(options, result);
  return kExitFull;
}

int RunTrackingBenchCommand(const BenchArgs& args) {
  TrackingBenchOptions options;
  options.seed = args.seed;
  options.frames = args.quick ? 60 : args.render_options.frames;
  options.pace_ms = args.pace_ms;
  options.drop_every = args.drop_every;
  try {
    options.Validate();
  } catch (const std::invalid_argument& e) {
    std::cerr << "handeye-bench --tracking: " << e.what() << "\n";
    return kExitBadInput;
  }
  std::cout << RunTrackingBench(options);
  return kExitFull;
}

int RunBench(const BenchArgs& args) {
  const std::vector<std::string> problems = CheckOutputs(args);
  if (!problems.empty()) {
    for (const std::string& p : problems) std::cerr << "handeye-bench: " << p << "\n";
    return kExitBadInput;
  }

  BenchRun run;
  run.command = CommandLine(args);
  run.trials = args.trials;
  run.seed = args.seed;
  run.pypi_python = args.pypi_python;
  run.plot_path = args.plot;
  std::vector<BenchScenario> scenarios;
  DefineSweeps(&run, &scenarios);

  AccuracyOptions accuracy;
  accuracy.trials = args.trials;
  accuracy.seed = args.seed;
  accuracy.visp_workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (!args.pypi_python.empty()) {
    accuracy.pypi.python = args.pypi_python;
    accuracy.pypi.script = args.pypi_script;
  } else {
    std::cerr << "handeye-bench: PyPI OpenCV harness unavailable (no --pypi-python; "
                 "scripts/bench_env.sh creates the venv and scripts/bench.sh passes it): "
                 "comparing against OpenCV 4.6 and ViSP only\n";
  }

  const auto accuracy_start = std::chrono::steady_clock::now();
  for (size_t k = 0; k < scenarios.size(); ++k) {
    ScenarioResult result = RunScenario(scenarios[k], accuracy);
    std::fprintf(stderr, "handeye-bench: [%zu/%zu] %s: %.1f s\n", k + 1, scenarios.size(),
                 scenarios[k].label.c_str(), result.seconds);
    if (!accuracy.pypi.python.empty() && !result.pypi_ran) {
      // One clear line, then no further attempts: the rest of the run is 4.6 only.
      std::cerr << "handeye-bench: PyPI OpenCV harness unavailable: " << result.pypi_message
                << "; continuing with OpenCV 4.6 and ViSP only\n";
      accuracy.pypi.python.clear();
    }
    if (!accuracy.pypi.python.empty() && result.pypi_message.empty() && k == 0) {
      std::cerr << "handeye-bench: PyPI OpenCV " << result.pypi_version << " through "
                << accuracy.pypi.python << "\n";
    }
    if (!result.visp_note.empty()) std::cerr << "handeye-bench: " << result.visp_note << "\n";
    run.scenarios.push_back(std::move(result));
  }
  run.accuracy_seconds = SecondsSince(accuracy_start);

  TimingOptions timing;
  timing.seed = args.seed;
  if (args.quick) {
    timing.streams = 5;
    timing.repetitions = 100;
    timing.max_batch_repetitions = 3;
    timing.min_batch_repetitions = 1;
  }
  run.load_before_timing = LoadAverage();
  run.hardware_threads = std::thread::hardware_concurrency();
  const auto timing_start = std::chrono::steady_clock::now();
  std::cerr << "handeye-bench: timing updates and batch recomputation\n";
  run.timing = RunTiming(timing);
  run.timing_seconds = SecondsSince(timing_start);

  const std::string report = FormatBenchReport(run);
  try {
    if (!args.markdown.empty()) io::WriteFileAtomically(args.markdown, report);
    WriteBenchPlot(run, args.plot);
  } catch (const io::IoError& e) {
    std::cout << report;
    std::cerr << "handeye-bench: " << e.what() << "\n";
    return kExitBadInput;
  }
  std::cout << report;
  std::cerr << "handeye-bench: plot written to " << args.plot << "\n";
  return kExitFull;
}

}  // namespace

int RunHandeyeBench(int argc, char** argv) {
  auto args = std::make_shared<BenchArgs>();
  args->pypi_script = DefaultPypiScript();
  int exit_code = kExitFull;
  CLI::App app{
      "handeye-bench: accuracy and timing benchmark against OpenCV (Debian 4.6 and PyPI) and "
      "ViSP on the OpenCV calibrateHandEye regression protocol; markdown report on stdout, PNG "
      "plot"};
  CLI::App* bench = &app;
  // A repeated option takes its last value, so that scripts/bench.sh's defaults can be
  // overridden by arguments appended to them.
  bench->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  CLI::Option* trials = bench->add_option("--trials", args->trials, "Seeded trials per scenario")
                            ->check(CLI::Range(1, 1000000))
                            ->capture_default_str();
  bench->add_option("--seed", args->seed, "Seed of the trials")->capture_default_str();
  bench->add_option("--plot", args->plot, "PNG file for the figure")->capture_default_str();
  bench->add_option("--markdown", args->markdown, "Also write the report to this file");
  bench->add_option("--pypi-python", args->pypi_python,
                    "Python with the PyPI opencv-python-headless (scripts/bench_env.sh makes "
                    "one); without it the PyPI OpenCV is left out");
  bench->add_option("--pypi-script", args->pypi_script,
                    "The harness that runs the PyPI OpenCV (scripts/peer_opencv.py)")
      ->capture_default_str();
  bench->add_flag("--quick", args->quick,
                  "Smoke run: " + std::to_string(kQuickTrials) +
                      " trials per scenario (unless --trials is given) and short timing");
  bench->add_flag("--render", args->render,
                  "Instead: time the synthetic-scene renderer (640 x 480, one thread; ms per "
                  "frame, median and p95) on a chessboard and textured boxes");
  bench->add_flag("--tracking", args->tracking,
                  "Instead: the targetless point tracking (ViSP KLT with a forward-backward check) "
                  "against OpenCV's Lucas-Kanade defaults on rendered frames: ms per frame and "
                  "endpoint errors against the truth");
  bench->add_option("--frames", args->render_options.frames, "With --render or --tracking: frames")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  bench->add_option("--pace-ms", args->pace_ms,
                    "With --tracking: sleep this long before each timed call (33: a 30 fps camera's "
                    "period), so that each starts on an idle core as it does live")
      ->capture_default_str();
  bench->add_option("--drop-every", args->drop_every,
                    "With --tracking: drop every Nth frame (neither tracker sees it, the stamps show "
                    "the gap), as a camera drops frames; 0: none")
      ->capture_default_str();
  bench->add_option("--supersampling", args->render_options.supersampling,
                    "With --render: sub-samples per pixel and axis")
      ->check(CLI::Range(1, 8))
      ->capture_default_str();
  bench->add_option("--visp-worker", args->visp_worker, "Internal: one ViSP worker process")
      ->expected(2)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->group("");
  bench->callback([args, trials, &exit_code] {
    if (!args->visp_worker.empty()) {
      exit_code = RunVispWorker(args->visp_worker[0], args->visp_worker[1]);
      return;
    }
    if (args->render) {
      exit_code = RunRenderBenchCommand(*args);
      return;
    }
    if (args->tracking) {
      exit_code = RunTrackingBenchCommand(*args);
      return;
    }
    if (args->quick && trials->count() == 0) args->trials = kQuickTrials;
    exit_code = RunBench(*args);
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitFull : kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "handeye-bench: internal error: " << e.what() << "\n";
    return kExitInternal;
  }
  return exit_code;
}

}  // namespace handeye::app
