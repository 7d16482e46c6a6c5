// train::train_run (include/gatedrccb/train/trainer.hpp) on a tiny dataset simulated here (the simulator API and the
// layout writer, --scale 0.1: gated 128×72, RCCB 384×216) with a tiny Gated-RCCB (the cpu preset shrunk:
// CREStereo-encoder backbones 8/8/16, D = 16, iterations {1, 1, 2}, gated crop 32×64):
//   - the training loss falls by >= 50 % within 60 steps on 2 frames (AdamW 2e-3, constant), with two validations
//     (val.csv, val.json, the best checkpoint);
//   - a run stopped by SIGTERM after step 2 (2 threads) and resumed to step 4 (1 thread) ends with the weights and
//     optimizer state of an uninterrupted 4-step run (1 thread), bit for bit; train.csv has a header + 4 lines;
//   - a truncated or corrupt checkpoint is refused with an error naming the file, the earlier one still verifies;
//   - a changed configuration is refused on resume unless forced; a dataset smaller than a batch names both numbers;
//   - the loader threads (prefetch.hpp) return make_train_batch's batches in order, pass a reader's error on, and
//     change no number of a run.
#include <doctest/doctest.h>

#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gatedrccb/core/generator.hpp>
#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/io/image.hpp>
#include <gatedrccb/io/atomic_file.hpp>
#include <gatedrccb/train/prefetch.hpp>
#include <gatedrccb/train/trainer.hpp>

#include "train_fixture.hpp"

namespace fs = std::filesystem;
namespace gr = gatedrccb;
namespace tr = gatedrccb::train;
using namespace traintest;

namespace {

tr::TrainOptions options(const std::string& out) {
  tr::TrainOptions o;
  o.dataset = dataset(4);
  o.out = out;
  o.handle_signals = true;
  o.on_log = [](const std::string&) {};
  return o;
}

}  // namespace

TEST_CASE("train_run: the loss of a tiny Gated-RCCB falls by half within 60 steps; validation every 30") {
  gr::set_num_threads(2);
  tr::RunConfig c = tiny(60);
  c.seed = 5;
  tr::TrainOptions o = options(tmp("drop"));
  // Two frames only: train on a split of frames 0 and 1.
  const std::string root = o.dataset;
  gr::io::write_file_atomic(root + "/splits/two.txt", std::string("000000\n000001\n"));
  c.data.split = "two";
  c.data.val_split = "two";  // validation on the training frames, whole, every 30 steps
  c.intervals.validate = 30;
  const tr::TrainResult r = tr::train_run(c, o);
  REQUIRE(r.losses.size() == 60);
  const double first = (r.losses[0] + r.losses[1]) / 2;
  double last = 0;
  for (size_t i = r.losses.size() - 4; i < r.losses.size(); ++i) last += r.losses[i] / 4;
  MESSAGE("loss: first two steps " << first << ", last four " << last << " (" << 100.0 * (1 - last / first)
                                   << " % lower)");
  CHECK(last <= 0.5 * first);
  CHECK(fs::exists(o.out + "/loss_curves.png"));
  CHECK(fs::exists(o.out + "/last.safetensors"));
  CHECK(fs::exists(o.out + "/last.json"));
  CHECK(gr::io::read_text_lines(o.out + "/val.csv").size() == 3);
  CHECK(fs::exists(o.out + "/val.json"));
  CHECK(tr::load_checkpoint_state(o.out, "best").best_step > 0);
}

TEST_CASE("train_run: stop by SIGTERM at step 2, resume, and get bitwise the weights of an uninterrupted run") {
  const tr::RunConfig c = tiny(4);
  // Uninterrupted, 1 thread.
  gr::set_num_threads(1);
  tr::TrainOptions a = options(tmp("a"));
  const tr::TrainResult ra = tr::train_run(c, a);
  CHECK(ra.finished);
  // Stopped by SIGTERM after step 2 (2 threads), then resumed with 1 thread.
  gr::set_num_threads(2);
  tr::TrainOptions b = options(tmp("b"));
  b.on_step = [](const tr::StepRecord& s) {
    if (s.step == 2) std::raise(SIGTERM);
  };
  const tr::TrainResult rb1 = tr::train_run(c, b);
  CHECK(rb1.signal == SIGTERM);
  CHECK(rb1.step == 2);
  CHECK_FALSE(rb1.finished);
  CHECK(fs::exists(b.out + "/ckpt-000002.state.json"));
  gr::set_num_threads(1);
  b.on_step = nullptr;
  b.resume = true;
  const tr::TrainResult rb2 = tr::train_run(c, b);
  CHECK(rb2.start_step == 2);
  CHECK(rb2.finished);
  for (const char* f : {"/last.safetensors", "/last.optim.safetensors", "/last.json"})
    CHECK_MESSAGE(gr::io::read_file_bytes(a.out + f) == gr::io::read_file_bytes(b.out + f), f);
  for (size_t i = 0; i < 2; ++i) CHECK(ra.losses[i + 2] == rb2.losses[i]);
  const auto lines = gr::io::read_text_lines(b.out + "/train.csv");
  CHECK(lines.size() == 5);
  CHECK(contains(lines[0], "step,loss,reproj"));
  // cs_training: multi-modal, the target's modality alone, multi-modal, the other modality alone.
  CHECK(contains(lines[1], ",multi,"));
  CHECK(contains(lines[2], ",uni-gated,"));
  CHECK(contains(lines[3], ",multi,"));
  CHECK(contains(lines[4], ",uni-rccb,"));

  // A changed configuration is refused (before anything is written).
  tr::RunConfig d = c;
  d.optimizer.lr = 1e-3;
  d.schedule.steps = 5;
  const std::string ec = error_of([&] { tr::train_run(d, b); });
  CHECK(contains(ec, "optimizer.lr"));
  CHECK(contains(ec, "--force"));

  // A truncated or corrupt checkpoint is refused; the earlier ones are kept and still verify.
  const std::string w = b.out + "/last.safetensors";
  auto bytes = gr::io::read_file_bytes(w);
  gr::io::write_file_atomic(w, bytes.data(), bytes.size() / 2);
  const std::string e1 = error_of([&] { tr::train_run(c, b); });
  CHECK(contains(e1, "last.safetensors is corrupt or truncated"));
  bytes[bytes.size() / 2] ^= 0x40;
  gr::io::write_file_atomic(w, bytes.data(), bytes.size());
  const std::string e2 = error_of([&] { tr::train_run(c, b); });
  CHECK(contains(e2, "last.safetensors is corrupt or truncated"));
  CHECK(contains(e2, "hash"));
  CHECK(tr::load_checkpoint_state(b.out, "ckpt-000002").step == 2);
  CHECK(tr::load_checkpoint_state(b.out, "ckpt-000004").step == 4);

  // Forced, from the intact ckpt-000004, one more step.
  b.force = true;
  b.resume_from = "ckpt-000004";
  const tr::TrainResult rf = tr::train_run(d, b);
  CHECK(rf.start_step == 4);
  CHECK(rf.step == 5);
}

TEST_CASE("train_run: a dataset smaller than a batch names both numbers") {
  tr::RunConfig c = tiny(2);
  c.data.batch = 5;
  tr::TrainOptions o = options(tmp("small"));
  const std::string e = error_of([&] { tr::train_run(c, o); });
  CHECK(contains(e, "4 frames"));
  CHECK(contains(e, "data.batch = 5"));
}

TEST_CASE("BatchPrefetcher: loader threads give the batches of make_train_batch, in order, and pass errors on") {
  gr::set_num_threads(2);
  const tr::RunConfig c = tiny(1);
  const tr::TrainFrames frames(dataset(4), "train");
  tr::BatchPrefetcher loader(frames, c, 3, 2, 3);
  for (int64_t k = 0; k < 6; ++k) {
    const int64_t pos = 3 + k * c.data.batch;
    CHECK(loader.position() == pos);
    const tr::TrainBatch got = loader.next();
    const tr::TrainBatch want = tr::make_train_batch(frames, c, pos, c.data.batch);
    CHECK(got.frames == want.frames);
    CHECK(got.clean.gated_left.to_vector() == want.clean.gated_left.to_vector());
    CHECK(got.input.rccb_left.to_vector() == want.input.rccb_left.to_vector());
    CHECK(got.clean.lidar_dense.to_vector() == want.clean.lidar_dense.to_vector());
    CHECK(got.clean.K_gated_left.to_vector() == want.clean.K_gated_left.to_vector());
  }
  // A frame that cannot be read fails the next() that needs it, with the reader's message.
  gr::io::write_file_atomic(dataset(4) + "/splits/broken.txt", std::string("000000\n999999\n"));
  const tr::TrainFrames broken(dataset(4), "broken");
  tr::BatchPrefetcher bad(broken, c, 0, 2, 2);
  std::string e;
  for (int k = 0; k < 2 && e.empty(); ++k) e = error_of([&] { bad.next(); });
  CHECK(contains(e, "999999"));
}

TEST_CASE("train_run: loader threads change no number (2 workers, prefetch 2 against none)") {
  gr::set_num_threads(2);
  tr::RunConfig c = tiny(3);
  const tr::TrainResult a = tr::train_run(c, options(tmp("loader0")));
  c.data.num_workers = 2;
  c.data.prefetch = 2;
  const tr::TrainResult b = tr::train_run(c, options(tmp("loader2")));
  REQUIRE(a.losses.size() == 3);
  CHECK(a.losses == b.losses);
  CHECK(gr::io::read_file_bytes(tmp("loader0") + "/last.optim.safetensors") ==
        gr::io::read_file_bytes(tmp("loader2") + "/last.optim.safetensors"));
}

namespace {

// Plain stereo data (data/plain_stereo.hpp, folder form) of `n` frames 64×96: a random texture, the right image the
// left shifted by d = 2 px (right(x) = left(x + 2)), KITTI PNG16 disparity 2·256 where the shift is defined.
std::string plain_stereo_dataset(int64_t n) {
  const std::string root = tmp("plain");
  for (const char* d : {"/left", "/right", "/disp"}) fs::create_directories(root + d);
  gr::Generator g(3);
  const int64_t H = 64, W = 96;
  for (int64_t f = 0; f < n; ++f) {
    std::vector<float> l(size_t(3 * H * W)), r(l.size()), d(size_t(H * W), 0.f);
    for (auto& v : l) v = float(g.randint(256));  // save_png8 takes 0..255
    for (int64_t c = 0; c < 3; ++c)
      for (int64_t y = 0; y < H; ++y)
        for (int64_t x = 0; x < W; ++x)
          r[size_t((c * H + y) * W + x)] = l[size_t((c * H + y) * W + std::min(W - 1, x + 2))];
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 2; x < W; ++x) d[size_t(y * W + x)] = 2.f * 256.f;  // KITTI: disparity × 256
    const std::string id = "f" + std::to_string(f);
    gr::io::save_png8(root + "/left/" + id + ".png", gr::Tensor<float>::from_vector({3, H, W}, l));
    gr::io::save_png8(root + "/right/" + id + ".png", gr::Tensor<float>::from_vector({3, H, W}, r));
    gr::io::save_png16(root + "/disp/" + id + ".png", gr::Tensor<float>::from_vector({1, H, W}, d));
  }
  return root;
}

}  // namespace

TEST_CASE("train_run: CREStereo on plain stereo data, validated with EPE, bad-N and D1-all") {
  gr::set_num_threads(2);
  tr::RunConfig c = tr::run_config_preset("crestereo");
  auto& m = c.model.crestereo;
  m.stem_channels = 8;
  m.layer_channels = {8, 8, 16};
  m.feature_channels = 16;
  m.attention_heads = 2;
  c.model.iters = 2;
  c.data.crop = {32, 64};
  c.data.val_split = "train";  // the whole dataset (no val.txt beside it)
  c.schedule.steps = 4;
  c.schedule.warmup = 1;
  c.schedule.decay_from = 2;
  c.intervals = {0, 0, 2};
  c.validate();
  tr::TrainOptions o = options(tmp("plain-run"));
  o.dataset = plain_stereo_dataset(3);
  const tr::TrainResult r = tr::train_run(c, o);
  CHECK(r.finished);
  REQUIRE(r.losses.size() == 4);
  for (double l : r.losses) CHECK(std::isfinite(l));
  const auto lines = gr::io::read_text_lines(o.out + "/val.csv");
  REQUIRE(lines.size() == 3);
  CHECK(contains(lines[0], "epe,bad1,bad2,bad3,d1_all"));
  CHECK(contains(lines[1], "2,3,"));  // step 2, 3 frames
  CHECK(tr::load_checkpoint_state(o.out, "best").best_step > 0);
  // Gated-RCCB does not train on it.
  tr::TrainOptions og = options(tmp("plain-gated"));
  og.dataset = o.dataset;
  const std::string e = error_of([&] { tr::train_run(tiny(1), og); });
  CHECK(contains(e, "plain stereo data"));
  // A val.txt beside the folder's left/ right/ is the validation split.
  gr::io::write_file_atomic(o.dataset + "/val.txt", std::string("left/f0.png right/f0.png disp/f0.png\n"));
  CHECK(tr::TrainFrames(o.dataset, "val").size() == 1);
  CHECK(tr::TrainFrames(o.dataset, "test").size() == 0);
}
