// The Gated-RCCB network's inference path from C++, in one file to copy from (docs/NETWORK.md, "Inference"):
//
//   gated_rccb_infer_example                                   the cpu config, random weights, random inputs
//   gated_rccb_infer_example --weights W.safetensors [--config C.json]   trained weights (config beside: W.json)
//   gated_rccb_infer_example --dataset DIR [--split test] [--frame 0]    one frame of a dataset in this project's
//                                                              layout (`gatedrccb simulate --out DIR --scale 0.1`)
//
// Builds (or loads) the model, runs one eval forward without a graph, brings the depth to the gated-left camera at
// the gated resolution, and prints the shapes and the time of each step. Weights and datasets need the I/O
// component (gatedrccb::io); without it only the first form is built.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

#include <gatedrccb/core/generator.hpp>
#include <gatedrccb/models/gated_rccb.hpp>
#include <gatedrccb/models/gated_rccb_infer.hpp>
#if defined(GATEDRCCB_WITH_IO)
#include <gatedrccb/data/collate.hpp>
#include <gatedrccb/data/own_layout.hpp>
#include <gatedrccb/train/gated_rccb_files.hpp>
#include <gatedrccb/train/model_inputs.hpp>
#endif

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string shape_of(const TF& t) { return t.defined() ? gr::shape_str(t.shape()) : std::string("(none)"); }

// Random images in [0, 1] and a plausible rectified rig: gated h×w, RCCB at the config's ratio, RCCB-left 0.2 m
// to the right of gated-left, both baselines 0.76 m.
gr::models::GatedRCCBInputs<float> random_inputs(const gr::models::GatedRCCBConfig& c, int64_t h, int64_t w) {
  gr::Generator gen(7);
  const int64_t s = c.resolution_ratio;
  gr::models::GatedRCCBInputs<float> in;
  in.gated_left = TF::rand({1, c.gated_channels, h, w}, gen);
  in.gated_right = TF::rand({1, c.gated_channels, h, w}, gen);
  in.rccb_left = TF::rand({1, c.rccb_channels, s * h, s * w}, gen);
  in.rccb_right = TF::rand({1, c.rccb_channels, s * h, s * w}, gen);
  const float f = 1.9f * float(w), fc = f * float(s);
  in.K_gated = TF::from_vector({1, 3, 3}, {f, 0, 0.5f * float(w - 1), 0, f, 0.5f * float(h - 1), 0, 0, 1});
  in.K_rccb = TF::from_vector({1, 3, 3}, {fc, 0, 0.5f * float(s * w - 1), 0, fc, 0.5f * float(s * h - 1), 0, 0, 1});
  in.X_rccb_to_gated = TF::from_vector({1, 4, 4}, {1, 0, 0, 0.2f, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1});
  in.baseline_gated = TF::full({1}, 0.76f);
  in.baseline_rccb = TF::full({1}, 0.76f);
  in.time_offset = TF::full({1}, 0.01f);
  return in;
}

}  // namespace

int main(int argc, char** argv) {
  std::string weights, config, dataset, split = "test";
  int64_t frame = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--weights") weights = value();
    else if (a == "--config") config = value();
    else if (a == "--dataset") dataset = value();
    else if (a == "--split") split = value();
    else if (a == "--frame") frame = std::atoll(value().c_str());
    else {
      std::fprintf(stderr, "usage: %s [--weights W.safetensors [--config C.json]] [--dataset DIR [--split S] "
                   "[--frame I]]\n", argv[0]);
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  try {
    auto t0 = std::chrono::steady_clock::now();
    std::shared_ptr<gr::models::GatedRCCBStereo<float>> model;
#if defined(GATEDRCCB_WITH_IO)
    if (!weights.empty()) {
      model = gr::train::load_gated_rccb<float>(weights, config).model;  // the config JSON beside the weights
      std::printf("loaded %s (%s)\n", weights.c_str(), gr::models::gated_rccb_architecture(model->config).c_str());
    }
#else
    if (!weights.empty() || !dataset.empty()) gr::fail("example", "--weights and --dataset need the I/O component");
#endif
    if (!model) {
      gr::Generator gen(1);
      model = std::make_shared<gr::models::GatedRCCBStereo<float>>(gr::models::GatedRCCBConfig::cpu(), gen);
      std::printf("built the cpu config with random weights\n");
    }
    model->eval();
    int64_t params = 0;
    for (const auto& p : model->named_parameters()) params += p.second.numel();
    std::printf("model: %.2f s, %lld parameters\n", seconds_since(t0), static_cast<long long>(params));

    t0 = std::chrono::steady_clock::now();
    gr::models::GatedRCCBInputs<float> in;
    if (!dataset.empty()) {
#if defined(GATEDRCCB_WITH_IO)
      gr::data::OwnDataset<float> ds(dataset, split);
      const gr::data::Sample<float> batch = gr::data::collate<float>({ds.get(frame)});
      in = gr::train::gated_rccb_inputs(batch, model->config);
      std::printf("frame %s of %s/%s\n", batch.ids[0].c_str(), dataset.c_str(), split.c_str());
#endif
    } else {
      in = random_inputs(model->config, 48, 80);
      std::printf("random inputs\n");
    }
    std::printf("inputs: %.2f s; gated_left %s, rccb_left %s\n", seconds_since(t0), shape_of(in.gated_left).c_str(),
                shape_of(in.rccb_left).c_str());

    t0 = std::chrono::steady_clock::now();
    const gr::models::GatedRCCBOutput<float> out = gr::models::gated_rccb_infer(*model, in);
    std::printf("forward: %.2f s; disparity %s, depth %s, albedo %s, ambient %s, xi %s\n", seconds_since(t0),
                shape_of(out.disparities.back()).c_str(), shape_of(out.depth).c_str(), shape_of(out.albedo).c_str(),
                shape_of(out.ambient).c_str(), shape_of(out.xi).c_str());

    t0 = std::chrono::steady_clock::now();
    const gr::models::GatedLeftDepth<float> gl = gr::models::depth_in_gated_left(out, in, model->config);
    std::printf("depth in gated-left: %.3f s; %s (%s), %lld pixels without a value\n", seconds_since(t0),
                shape_of(gl.depth).c_str(), gl.method.c_str(), static_cast<long long>(gl.total_uncovered()));
    return 0;
  } catch (const gr::Error& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
}
