// `gatedrccb simulate`: renders procedural frames of the paper's sensor rig into this project's dataset layout
// (data/own_layout.hpp, docs/SIMULATOR.md). Same seed -> byte-identical files for any --threads; a run that was
// interrupted is resumed by running it again (complete frames are skipped).
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/data/own_layout_writer.hpp>
#include <gatedrccb/imaging/simulator.hpp>

#include "commands.hpp"
#include "progress.hpp"

namespace {

struct SimulateOptions {
  std::string out;
  int64_t frames = 1;
  uint64_t seed = 0;
  double scale = 0.25;
  std::string conditions = "day,night";
  double fog = 0.0;
  int threads = 0;
  bool raw = false;
  bool quiet = false;
};

int run_simulate(const SimulateOptions& o) {
  using namespace gatedrccb;
  std::vector<bool> nights;
  std::stringstream ss(o.conditions);
  std::string c;
  while (std::getline(ss, c, ',')) {
    if (c == "day") nights.push_back(false);
    else if (c == "night") nights.push_back(true);
    else fail("simulate", "--conditions: unknown condition '", c, "' (expected day and/or night)");
  }
  check(!nights.empty(), "simulate", "--conditions is empty");
  check(o.frames >= 1, "simulate", "--frames must be >= 1");
  check(o.scale > 0 && o.scale <= 1, "simulate", "--scale must be in (0, 1], got ", o.scale);
  check(o.fog >= 0, "simulate", "--fog must be >= 0");
  if (o.threads > 0) set_num_threads(o.threads);
  imaging::SimConfig cfg;
  cfg.scale = o.scale, cfg.fog = o.fog, cfg.raw_mosaic = o.raw;
  data::prepare_root(o.out, o.raw);
  // Resuming into a folder rendered at another scale would mix resolutions: refuse.
  if (io::file_exists(o.out + "/calib.json")) {
    const io::Calibration old = io::load_calibration(o.out + "/calib.json");
    if (old.extra.contains("scale") && old.extra["scale"].is_number() && old.extra["scale"].get<double>() != o.scale)
      fail("simulate", o.out, " holds frames rendered at --scale ", old.extra["scale"].get<double>(),
           "; use another --out or the same scale");
  }
  io::save_calibration(o.out + "/calib.json", data::rig_calibration(imaging::Rig::make(o.scale), cfg));
  gatedrccb_cli::Progress bar("simulate", o.frames, "frames", o.quiet);
  std::vector<std::pair<uint64_t, bool>> done;
  int64_t skipped = 0;
  for (int64_t i = 0; i < o.frames; ++i) {
    const bool night = nights[size_t(i) % nights.size()];
    const std::string id = data::frame_id(uint64_t(i));
    if (data::frame_complete(o.out, id, o.raw)) {
      ++skipped;
    } else {
      cfg.night = night;
      const imaging::FrameData f = imaging::simulate_frame(o.seed, uint64_t(i), cfg);
      data::write_frame(o.out, id, f);
    }
    done.emplace_back(uint64_t(i), night);
    bar.update(i + 1);
  }
  data::write_splits(o.out, done);
  if (!o.quiet)
    std::fprintf(stderr, "simulate: %lld frames in %s (%lld already there)\n", static_cast<long long>(o.frames),
                 o.out.c_str(), static_cast<long long>(skipped));
  return 0;
}

gatedrccb_cli::Registrar reg({"simulate", "Render procedural gated + RCCB stereo frames with ground truth",
                              [](CLI::App& sub) -> std::function<int()> {
                                auto o = std::make_shared<SimulateOptions>();
                                sub.add_option("--out", o->out, "output folder (created)")->required();
                                sub.add_option("--frames", o->frames, "number of frames")->capture_default_str();
                                sub.add_option("--seed", o->seed, "random seed")->capture_default_str();
                                sub.add_option("--scale", o->scale,
                                               "resolution scale in (0, 1]: 1 = gated 1280x720, RCCB 3840x2160")
                                    ->capture_default_str();
                                sub.add_option("--conditions", o->conditions,
                                               "comma-separated list cycled over the frames: day,night")
                                    ->capture_default_str();
                                sub.add_option("--fog", o->fog, "fog attenuation sigma [1/m] (0 clear; 0.03 ~ 100 m visibility)")
                                    ->capture_default_str();
                                sub.add_option("--threads", o->threads, "threads (0: the library default)")
                                    ->capture_default_str();
                                sub.add_flag("--raw", o->raw, "also write the raw RCCB mosaics (16-bit, linear)");
                                sub.add_flag("--quiet", o->quiet, "no progress bar");
                                return [o]() { return run_simulate(*o); };
                              }});

}  // namespace
