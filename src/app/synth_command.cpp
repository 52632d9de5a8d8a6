// `handeye synth SCENARIO.yaml --out DIR`: the synthetic robot world as an LCM log.

#include <iomanip>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include "commands.h"
#include "handeye/io/pose_file.h"
#include "handeye/io/scenario_file.h"
#include "synth_world.h"
#include "vision_module.h"

namespace handeye::app {
namespace {

struct SynthArgs {
  std::string scenario;
  std::string out_dir;
};

int RunSynth(const SynthArgs& args) {
  const io::Scenario scenario = io::ReadScenarioFile(args.scenario);
  const VisionModuleApi& vision = LoadVisionModule("synth");
  SynthSummary s;
  try {
    s = vision.synthesize_world(scenario, args.out_dir);
  } catch (const std::invalid_argument& e) {
    // A value of the scenario that the parser lets through but the world refuses.
    throw io::InputError({{args.scenario, 0, e.what()}});
  }
  std::cout << "handeye synth: " << args.scenario << " -> " << s.log_path << "\n"
            << "  " << std::fixed << std::setprecision(2) << s.duration_s << " s, "
            << s.waypoints << " waypoints (" << s.redraws << " preset draws discarded), "
            << s.joint_states << " joint states, " << s.images << " images ("
            << s.dropped_frames << " dropped), render " << std::setprecision(1)
            << s.render_ms_median << " ms/frame median\n"
            << "  truth: " << s.truth_path << "\n";
  return kExitFull;
}

}  // namespace

void AddSynthCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<SynthArgs>();
  CLI::App* cmd = app.add_subcommand(
      "synth", "Simulate a robot with a camera as the scenario describes and write an LCM log "
               "(joint states and rendered images) plus truth.json. Examples: config/scenarios/.");
  cmd->add_option("scenario", args->scenario, "scenario YAML file")->required();
  cmd->add_option("--out", args->out_dir, "output directory (synth.lcm, truth.json)")->required();
  SetCommandRun(cmd, exit_code, [args]() { return RunSynth(*args); });
}

}  // namespace handeye::app
