// The dermis program: a table of verbs (engine/cli/<verb>.cpp, each a thin layer over one
// library call) and the one edge where errors become exit codes: 0 ok, 2 usage or a setting
// (SettingsError), 3 bad input (InputError), 4 cannot write (WriteError), 5 some items of a batch failed, 6 low coverage, 130 interrupted
// (143 on SIGTERM), 1 anything else. Process plumbing (engine/process/) is set up here.
#include <tbb/global_control.h>

#include <pthread.h>
#include <signal.h>

#include <csignal>

#include <iostream>
#include <map>
#include <memory>

#include "engine/cli/verbs.hpp"
#include "engine/process/huge_pages.hpp"
#include "engine/process/signals.hpp"
#include "formats/error.hpp"
#include "formats/interrupt.hpp"

using namespace dermis;
using namespace dermis::cli;

namespace {

constexpr int kExitUsage = 2, kExitInput = 3, kExitWrite = 4, kExitInterrupted = 130;

const Verb kVerbs[] = {
    {"simplify", "Make a control model from a scan (meshoptimizer, quadric edge collapse)", attach_simplify},
    {"subdivide", "Loop subdivision (Loop 1987; crease rules on boundary and non-manifold edges)", attach_subdivide},
    {"capture", "Simplify a scan into a control and capture it as a 3D skin on it, into one folder (the unit of batch capture)", attach_capture},
    {"parameterize", "Capture a scan as a 3D skin on a control model (thesis 4.2-4.3)", attach_parameterize},
    {"reconstruct", "Rebuild a scan from its 3D skin on a (possibly edited) control (thesis 4.4)", attach_reconstruct},
    {"compare", "Metro-style distances between two meshes, both ways, and Hausdorff", attach_compare},
    {"info", "Describe a .skin (verifying every chunk) or a mesh (soundness counts)", attach_info},
    {"fit", "Feature-based model: deform a generic model onto a scan's feature points (RBF, thesis 3.2)", attach_fit},
    {"refine", "Shape refinement: project a preliminary model's vertices onto the scan (thesis 3.3.2)", attach_refine},
    {"preview", "Render meshes headless to PNG (Embree ray casting); --against: heat map of the distance to a reference", attach_preview},
    {"report", "One self-contained HTML page for a hierarchy folder (or any folder of meshes)", attach_report},
    {"landmarks", "Derive a scan's feature points from the generic model (similarity ICP, then snapped to the scan)", attach_landmarks},
    {"hierarchy", "The multi-resolution hierarchy: feature-based, low, medium, high, details, 3D skins (thesis ch. 3)", attach_hierarchy},
    {"detail", "Skin detail: offsets refined - preliminary (thesis eq. 3.10, 3.11)", attach_detail},
    {"recompose", "Preliminary model + skin detail (thesis eq. 3.12)", attach_recompose},
    {"transform", "Scale, then rotate (degrees about x, y, z), both about the origin, then translate a mesh: an edited control", attach_transform},
    {"transfer", "3D skin transfer: one face's skin rebuilt on another's level model (thesis 5.1: aging, rejuvenation, resolution)", attach_transfer},
    {"average", "Center face of hierarchies, level by level, and their center details (thesis 5.2.1, 5.3.1)", attach_average},
    {"exaggerate", "Shape exaggeration against a center face, then the scan rebuilt from its 3D skin (thesis 5.2)", attach_exaggerate},
    {"exaggerate-detail", "Skin detail exaggeration against a center detail, recomposed (thesis 5.3)", attach_exaggerate_detail},
    {"batch", "capture or hierarchy over many scans (folders, lists, archives): resumable ledger, --jobs, Slurm arrays", attach_batch},
    {"generate", "Write a procedural scan-like surface (for demos and derived benchmarks)", attach_generate},
};

// CLI11's help, without the {false} it prints after a flag that sets false (--keep-missed): the
// description says what the flag does.
class HelpFormatter : public CLI::Formatter {
 public:
  std::string make_option_name(const CLI::Option* opt, bool is_positional) const override {
    std::string name = CLI::Formatter::make_option_name(opt, is_positional);
    for (std::size_t open; (open = name.find('{')) != std::string::npos;) {
      const std::size_t close = name.find('}', open);
      if (close == std::string::npos) break;
      name.erase(open, close - open + 1);
    }
    return name;
  }
};

int fail(int code, const std::string& message) {
  std::cerr << "dermis: error: " << message << "\n";
  return code;
}

}  // namespace

int main(int argc, char** argv) {
  // SIGINT and SIGTERM wait (blocked, which an exec keeps) until the handlers are in place, so a
  // Ctrl-C during the start and the re-exec is honoured rather than killing the process.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  reexec_with_huge_pages(argv);
  install_interrupt_handlers();
  pthread_sigmask(SIG_UNBLOCK, &stop_signals, nullptr);
  CLI::App app{"dermis: 3D-skin capture and reconstruction of high-resolution scans (Soon 2006)"};
  // The parser's errors in the same form as the others ("dermis: error: ...").
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return "dermis: error: " + std::string(e.what()) + "\nRun with --help for more information.\n";
  });
  app.formatter(std::make_shared<HelpFormatter>());
  app.require_subcommand(1);
  app.set_version_flag("--version", "dermis 0.1.0 (writes skin formats 2.0, 2.1 and 2.4; reads 1.0-2.4: 2.4, its lattice classes, range-coded classes and capture control by reference, from 2026-12-25; triangle chunks of modes 0-6: the order-keeping codec, modes 4 and 5, and first uses through the sequence codec, mode 6, from 2026-12-25)");
  Common common;
  std::map<const CLI::App*, Run> runs;
  for (const Verb& v : kVerbs) {
    CLI::App* sub = app.add_subcommand(v.name, v.summary);
    runs[sub] = v.attach(sub, common);
  }
  if (argc > 1 && argv[1][0] != '-') {
    bool known = false;
    std::string list;
    for (const Verb& v : kVerbs) {
      known = known || std::string(argv[1]) == v.name;
      list += (list.empty() ? "" : ", ") + std::string(v.name);
    }
    if (!known) {
      std::cerr << "dermis: unknown verb '" << argv[1] << "'; the verbs are " << list << " (dermis VERB --help)\n";
      return kExitUsage;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitUsage;
  }
  std::unique_ptr<tbb::global_control> threads_limit;
  if (common.threads > 0)
    threads_limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, common.threads);
  try {
    for (const auto& [sub, run] : runs)
      if (sub->parsed()) {
        const int code = run();
        if (code == 130 || code == 128 + SIGTERM) return code;  // a verb that reported its own interruption (batch)
        if (interrupt_requested()) {
          // The signal came after the verb had finished: whatever it wrote is complete and stays
          // (the exit code still says the run was interrupted, so that a loop of runs stops).
          std::cerr << "dermis: interrupted after the verb had finished; its output, if any, is complete\n";
          return interrupt_signal() == SIGTERM ? 128 + SIGTERM : kExitInterrupted;
        }
        return code;
      }
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitUsage;
  } catch (const SettingsError& e) {
    return fail(kExitUsage, e.what());
  } catch (const InputError& e) {
    return fail(kExitInput, e.what());
  } catch (const WriteError& e) {
    return fail(kExitWrite, e.what());
  } catch (const Interrupted&) {
    std::cerr << "dermis: interrupted; no output was written\n";
    return interrupt_signal() == SIGTERM ? 128 + SIGTERM : kExitInterrupted;
  } catch (const std::bad_alloc&) {
    return fail(1, "out of memory");
  } catch (const std::exception& e) {
    return fail(1, e.what());
  }
  return kExitUsage;
}
