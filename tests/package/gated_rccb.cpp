// The Gated-RCCB inference path as a user of the installed package writes it: a tiny random GatedRCCBStereo,
// its weights and config JSON saved (<name>.safetensors + <name>.json), loaded back, one eval forward, the depth
// brought to gated-left; the shapes checked. Needs the io component (gatedrccb::io). Prints "ok".
#include <gatedrccb/gatedrccb.hpp>

#include <cstdio>
#include <filesystem>
#include <string>

#include <unistd.h>

int main() {
  namespace gr = gatedrccb;
  using TF = gr::Tensor<float>;
  try {
    gr::models::GatedRCCBConfig c = gr::models::GatedRCCBConfig::cpu();
    c.backbone = gr::models::BackboneKind::CREStereo;  // small and quick: 8/8/16-wide encoders, 16 channels
    c.encoder_stem = 8;
    c.encoder_layers = {8, 8, 16};
    c.feature_channels = 16;
    c.attention_heads = 2;
    c.iterations = {1, 1, 1};
    c.posenet_hidden = 8;
    c.resolution_ratio = 2;
    gr::Generator gen(1);
    gr::models::GatedRCCBStereo<float> model(c, gen);

    const std::filesystem::path dir =
        std::filesystem::temp_directory_path() / ("gatedrccb_consumer_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    const std::string weights = (dir / "tiny.safetensors").string();
    gr::train::save_gated_rccb(model, weights);  // also writes tiny.json beside the weights
    const gr::train::LoadedGatedRCCB<float> loaded = gr::train::load_gated_rccb<float>(weights);

    gr::models::GatedRCCBInputs<float> in;
    in.gated_left = TF::rand({1, 5, 16, 24}, gen);
    in.gated_right = TF::rand({1, 5, 16, 24}, gen);
    in.rccb_left = TF::rand({1, 3, 32, 48}, gen);
    in.rccb_right = TF::rand({1, 3, 32, 48}, gen);
    in.K_gated = TF::from_vector({1, 3, 3}, {20, 0, 11.5f, 0, 20, 7.5f, 0, 0, 1});
    in.K_rccb = TF::from_vector({1, 3, 3}, {40, 0, 23.5f, 0, 40, 15.5f, 0, 0, 1});
    in.X_rccb_to_gated = TF::from_vector({1, 4, 4}, {1, 0, 0, 0.2f, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1});
    in.baseline_gated = TF::full({1}, 0.76f);
    in.baseline_rccb = TF::full({1}, 0.76f);
    const gr::models::GatedRCCBOutput<float> out = gr::models::gated_rccb_infer(*loaded.model, in);
    const gr::models::GatedLeftDepth<float> gl = gr::models::depth_in_gated_left(out, in, loaded.model->config);
    std::filesystem::remove_all(dir);
    if (out.depth.shape() != gr::Shape{1, 1, 32, 48} || gl.depth.shape() != gr::Shape{1, 1, 16, 24} ||
        out.albedo.shape() != gr::Shape{1, 1, 16, 24} || gl.total_uncovered() != 0) {
      std::puts("wrong shapes");
      return 1;
    }
  } catch (const gr::Error& e) {
    std::printf("error: %s\n", e.what());
    return 1;
  }
  std::puts("ok");
  return 0;
}
