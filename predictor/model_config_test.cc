#include "predictor/model_config.h"

#include <cstring>

#include "gtest/gtest.h"

namespace dcm::predictor {
namespace {

TEST(ModelConfigTest, DefaultsArePaperAndSganP) {
  const ModelConfig c;
  EXPECT_EQ(c.obs_len, 10);
  EXPECT_EQ(c.pred_len, 8);
  EXPECT_EQ(c.patch_size, 10);
  EXPECT_EQ(c.patch_stride, 1);
  EXPECT_FALSE(c.decoder_map_read);
  EXPECT_DOUBLE_EQ(c.w_image, 0.05);
  EXPECT_DOUBLE_EQ(c.w_labels, 0.05);
  EXPECT_DOUBLE_EQ(c.w_sparsity, 0.5);
  EXPECT_DOUBLE_EQ(c.w_score, 1.0);
  EXPECT_DOUBLE_EQ(c.w_traj, 0.1);
  EXPECT_EQ(c.embedding_dim, 16);
  EXPECT_EQ(c.encoder_hidden, 32);
  EXPECT_EQ(c.decoder_hidden, 32);
  EXPECT_EQ(c.bottleneck_dim, 8);
  EXPECT_EQ(c.noise_dim, 8);
  EXPECT_TRUE(ValidateModelConfig(c).ok());
}

TEST(ModelConfigTest, JsonRoundTrip) {
  ModelConfig c;
  c.use_pooling = false;
  c.map_features = 3;
  c.noise_mix = NoiseMix::kPerAgent;
  c.noise_type = NoiseType::kUniform;
  c.w_traj = 0.25;
  c.residual_decoder = false;
  c.patch_jitter_px = 7.5;
  c.map_predictor_grad = 0.25;
  c.patch_stride = 3;
  c.decoder_map_read = true;
  const nlohmann::json j = ModelConfigToJson(c);
  EXPECT_EQ(j.at("noise_mix"), "per_agent");
  auto back = ModelConfigFromJson(j);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(ModelConfigToJson(*back), j);
  EXPECT_FALSE(back->use_pooling);
  EXPECT_EQ(back->map_features, 3);
  EXPECT_FALSE(back->residual_decoder);
  EXPECT_DOUBLE_EQ(back->patch_jitter_px, 7.5);
  EXPECT_DOUBLE_EQ(back->map_predictor_grad, 0.25);
  EXPECT_EQ(back->patch_stride, 3);
  EXPECT_TRUE(back->decoder_map_read);
}

TEST(ModelConfigTest, MissingFieldsKeepDefaults) {
  auto c = ModelConfigFromJson(nlohmann::json{{"patch_size", 12}});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->patch_size, 12);
  EXPECT_EQ(c->obs_len, 10);
  EXPECT_DOUBLE_EQ(c->patch_jitter_px, 0.0);
  EXPECT_EQ(c->patch_stride, 1);  // written before the field: the paper's
  EXPECT_FALSE(c->decoder_map_read);
  // Written before the residual decoder existed: SGAN's decoder.
  EXPECT_TRUE(ModelConfig{}.residual_decoder);
  EXPECT_FALSE(c->residual_decoder);
  auto residual = ModelConfigFromJson(nlohmann::json{{"residual_decoder", true}});
  ASSERT_TRUE(residual.ok()) << residual.status();
  EXPECT_TRUE(residual->residual_decoder);
  EXPECT_TRUE(ModelConfigFromJson(ModelConfigToJson(ModelConfig{}))
                  ->residual_decoder);
}

TEST(ModelConfigTest, ErrorsNameTheField) {
  auto unknown = ModelConfigFromJson(nlohmann::json{{"patch_sise", 12}});
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.status().message().find("patch_sise"), std::string::npos);

  auto type = ModelConfigFromJson(nlohmann::json{{"use_maps", 1}});
  ASSERT_FALSE(type.ok());
  EXPECT_NE(type.status().message().find("use_maps"), std::string::npos);

  auto stride = ModelConfigFromJson(nlohmann::json{{"patch_stride", 0}});
  ASSERT_FALSE(stride.ok());
  EXPECT_NE(stride.status().message().find("patch_stride"), std::string::npos);

  auto frac = ModelConfigFromJson(nlohmann::json{{"patch_size", 1.5}});
  ASSERT_FALSE(frac.ok());
  EXPECT_NE(frac.status().message().find("patch_size"), std::string::npos);

  auto noise = ModelConfigFromJson(nlohmann::json{{"noise_dim", 32}});
  ASSERT_FALSE(noise.ok());
  EXPECT_NE(noise.status().message().find("noise_dim"), std::string::npos);

  auto mix = ModelConfigFromJson(nlohmann::json{{"noise_mix", "ped"}});
  ASSERT_FALSE(mix.ok());
  EXPECT_NE(mix.status().message().find("noise_mix"), std::string::npos);

  auto labels = ModelConfigFromJson(nlohmann::json{{"use_maps", false}});
  ASSERT_FALSE(labels.ok());  // use_labels defaults to true
  EXPECT_NE(labels.status().message().find("use_labels"), std::string::npos);

  auto jitter = ModelConfigFromJson(nlohmann::json{{"patch_jitter_px", -1.0}});
  ASSERT_FALSE(jitter.ok());
  EXPECT_NE(jitter.status().message().find("patch_jitter_px"),
            std::string::npos);

  for (double share : {-0.1, 1.5}) {
    auto grad = ModelConfigFromJson(
        nlohmann::json{{"map_predictor_grad", share}});
    ASSERT_FALSE(grad.ok()) << share;
    EXPECT_NE(grad.status().message().find("map_predictor_grad"),
              std::string::npos);
  }
  auto old = ModelConfigFromJson(nlohmann::json::object());
  ASSERT_TRUE(old.ok());
  EXPECT_EQ(old->map_predictor_grad, 1.0);  // configs before the field

  EXPECT_FALSE(ModelConfigFromJson(nlohmann::json::array()).ok());
}

TEST(ModelConfigTest, PaperRows) {
  auto sgan = ModelConfigForRow("sgan");
  ASSERT_TRUE(sgan.ok());
  EXPECT_FALSE(sgan->use_maps);
  EXPECT_FALSE(sgan->use_pooling);
  auto sganp = ModelConfigForRow("sgan-p");
  ASSERT_TRUE(sganp.ok());
  EXPECT_FALSE(sganp->use_maps);
  EXPECT_TRUE(sganp->use_pooling);
  auto ours = ModelConfigForRow("ours");
  ASSERT_TRUE(ours.ok());
  EXPECT_TRUE(ours->use_maps && ours->use_pooling && ours->use_labels);
  auto nop = ModelConfigForRow("ours-no-pooling");
  ASSERT_TRUE(nop.ok());
  EXPECT_TRUE(nop->use_maps && !nop->use_pooling && nop->use_labels);
  auto nol = ModelConfigForRow("ours-no-labels");
  ASSERT_TRUE(nol.ok());
  EXPECT_TRUE(nol->use_maps && nol->use_pooling && !nol->use_labels);
  for (const char* row :
       {"sgan", "sgan-p", "ours", "ours-no-pooling", "ours-no-labels"}) {
    EXPECT_TRUE(ValidateModelConfig(*ModelConfigForRow(row)).ok()) << row;
  }
  EXPECT_FALSE(ModelConfigForRow("ours-nolabels").ok());
  // The variety-trained twins: the row's flags plus the sampling recipe.
  for (const char* row : {"sgan-20v", "sgan-p-20v", "ours-20v",
                          "ours-no-pooling-20v", "ours-no-labels-20v"}) {
    auto twin = ModelConfigForRow(row);
    ASSERT_TRUE(twin.ok()) << row;
    const std::string base(row, std::strlen(row) - 4);
    auto plain = ModelConfigForRow(base);
    ASSERT_TRUE(plain.ok()) << base;
    EXPECT_EQ(plain->best_k, 1) << base;
    EXPECT_FALSE(plain->mode_first_sample) << base;
    EXPECT_EQ(twin->best_k, 20) << row;
    EXPECT_TRUE(twin->variety_per_agent && twin->mode_first_sample) << row;
    EXPECT_EQ(twin->noise_mix, NoiseMix::kPerAgent) << row;
    EXPECT_EQ(twin->use_maps, plain->use_maps) << row;
    EXPECT_EQ(twin->use_pooling, plain->use_pooling) << row;
    EXPECT_EQ(twin->use_labels, plain->use_labels) << row;
    EXPECT_TRUE(ValidateModelConfig(*twin).ok()) << row;
  }
  EXPECT_FALSE(ModelConfigForRow("ours-20").ok());
  EXPECT_FALSE(ModelConfigForRow("-20v").ok());
}

}  // namespace
}  // namespace dcm::predictor
