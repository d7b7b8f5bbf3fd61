// One training update of the Deep Context Maps model, shared by the
// training loop (train.cc) and the benchmark (bench/). Includes LibTorch:
// keep it out of headers that do not need it. Throws c10::Error on bad
// input (callers catch at their boundary).
#ifndef DCM_TRAINER_TRAIN_STEP_H_
#define DCM_TRAINER_TRAIN_STEP_H_

#include <memory>
#include <vector>

#include <torch/torch.h>

#include "predictor/context_maps.h"
#include "predictor/deep_context_model.h"
#include "predictor/map_auxiliary.h"

namespace dcm::trainer {

class Communicator;  // trainer/distributed_sync.h

// This rank's part of a data-parallel step (docs/training.md, "Several
// processes").
struct ParallelStep {
  // The group. Required.
  Communicator* comm = nullptr;
  // This rank's agents in the step's batch divided by the agents of the
  // whole (global) batch: the weight of its trajectory and adversarial
  // losses, so the summed gradient is the single-process one.
  double share = 1.0;
};

// Optional inputs of TrainStep.
struct StepOptions {
  // Generator noise of the discriminator step's generator pass and of each
  // of the best_k generator-step passes ([S or B, noise_dim], as
  // predictor::SampleNoise). Undefined / missing: drawn from the global
  // torch generator.
  torch::Tensor d_noise;
  std::vector<torch::Tensor> g_noise;
  // Data-parallel step; null = single process.
  const ParallelStep* parallel = nullptr;
  // Per scene the off-walkable penalty image [H, W] (maps::OffWalkableDensity;
  // undefined for a scene without labels), used when the config's
  // w_off_walkable > 0; null = none.
  const std::vector<torch::Tensor>* off_walkable = nullptr;
};

// The unweighted loss terms of one step (0 for inactive terms).
struct StepLosses {
  double d_loss = 0, g_total = 0, g_score = 0, g_traj = 0;
  double image = 0, labels = 0, sparsity = 0;
  double off_walkable = 0;
};

// Returns Adam over the generator's parameters in two groups: the networks
// at `learning_rate`, and (with maps) the maps at learning_rate *
// map_learning_rate_scale with `map_weight_decay`.
std::unique_ptr<torch::optim::Adam> MakeGeneratorOptimizer(predictor::DeepContextModel& model,
                                                           double learning_rate,
                                                           double map_learning_rate_scale,
                                                           double map_weight_decay);

// One discriminator step then one generator step on `batch` (the paper's
// alternation). The generator runs without gradient in the D step and the
// maps enter D detached, so the D step changes D only. With maps, fresh
// auxiliary patch corners are drawn into `aux` from `aux_generator`.
// Gradient norms are clipped when the clips are > 0.
//
// With options.parallel (a collective: every rank calls it once per step):
// `batch` holds this rank's windows of the global batch and may be empty
// (obs_abs undefined); the D and generator-network gradients are summed
// over the ranks (each weighted by its share), the maps' gradients stay
// local (only the owner updates a map), the auxiliary losses run on every
// rank over all scenes (ShareAuxPatches) and the returned losses are the
// global batch's.
StepLosses TrainStep(predictor::DeepContextModel& model, const predictor::TrajectoryBatch& batch,
                     std::vector<predictor::SceneAuxInputs>& aux, at::Generator& aux_generator,
                     torch::optim::Optimizer& g_opt, torch::optim::Optimizer& d_opt,
                     double g_clip, double d_clip, const StepOptions& options = {});

}  // namespace dcm::trainer

#endif  // DCM_TRAINER_TRAIN_STEP_H_
