// `handeye synth SCENARIO.yaml --out DIR`: the synthetic robot world as an LCM log.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include "commands.h"
#include "handeye/io/atomic_file.h"
#include "handeye/io/scenario_file.h"
#include "handeye/robot/kinematics.h"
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
  const SynthSummary s = LoadVisionModule("synth").synthesize_world(scenario, args.out_dir);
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
  cmd->callback([args, exit_code]() {
    try {
      *exit_code = RunSynth(*args);
    } catch (const VisionModuleError& e) {
      std::cerr << "handeye: " << e.what() << "\n";
      *exit_code = kExitInternal;
    } catch (const io::InputError& e) {
      std::cerr << "handeye synth: " << e.what() << "\n";
      *exit_code = kExitBadInput;
    } catch (const robot::KinematicsError& e) {
      std::cerr << "handeye synth: " << e.what() << "\n";
      *exit_code = kExitBadInput;
    } catch (const std::invalid_argument& e) {
      std::cerr << "handeye synth: " << args->scenario << ": " << e.what() << "\n";
      *exit_code = kExitBadInput;
    } catch (const io::IoError& e) {
      std::cerr << "handeye synth: " << e.what() << "\n";
      *exit_code = kExitBadInput;
    } catch (const std::filesystem::filesystem_error& e) {
      std::cerr << "handeye synth: " << e.what() << "\n";
      *exit_code = kExitBadInput;
    } catch (const std::runtime_error& e) {
      std::cerr << "handeye synth: " << args->scenario << ": " << e.what() << "\n";
      *exit_code = kExitBadInput;
    }
  });
}

}  // namespace handeye::app
