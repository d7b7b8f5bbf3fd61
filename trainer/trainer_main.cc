// dcm-train: data inspection, baselines evaluation and (later) training.
// Parses flags, calls the command library, prints one line on error.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>
#include <vector>

#include "common/allocator.h"
#include "trainer/commands.h"
#include "trainer/distributed.h"
#include "trainer/experiment.h"

namespace {

void AddSceneFlags(CLI::App* cmd, dcm::trainer::SceneSelection* s,
                   bool data_root_required) {
  auto* root = cmd->add_option(
      "--data-root", s->data_root,
      "Directory the scene description's paths are relative to");
  if (data_root_required) root->required()->check(CLI::ExistingDirectory);
  cmd->add_option(
         "--scene-file", s->scene_file,
         "Scene description JSON (default: the built-in ETH/UCY description)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--scenes", s->only, "Only these scenes (comma separated)")
      ->delimiter(',');
}

// --protocol and its --image-root (data summary, eval).
void AddProtocolFlags(CLI::App* cmd, dcm::trainer::SceneSelection* s) {
  cmd->add_option("--protocol", s->protocol,
                  "paper: the scene descriptions, split on time; loo: the "
                  "ETH/UCY leave-one-scene-out layout at --data-root "
                  "(../shared/data/ethucy_loo; --scenes then names test "
                  "scenes, --scene-file replaces ethucy_loo.json)")
      ->capture_default_str()
      ->check(CLI::IsMember({"paper", "loo"}));
  cmd->add_option("--image-root", s->image_root,
                  "With --protocol loo: the cameras' H.txt, reference images "
                  "and masks (default: DATA_ROOT/../ethucy)")
      ->check(CLI::ExistingDirectory);
}

// Flags shared by `train` and `experiment` for the learned models.
// Returns the --epochs option so callers can tell whether it was given.
CLI::Option* AddLearnedFlags(CLI::App* cmd,
                             dcm::trainer::TrainCommandOptions* o) {
  auto& t = o->train;
  CLI::Option* epochs = cmd->add_option("--epochs", t.epochs, "Training epochs")
                            ->capture_default_str()
                            ->check(CLI::PositiveNumber);
  cmd->add_option("--batch-size", t.batch_size, "Windows per batch")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--windows-per-epoch", t.windows_per_epoch,
                  "Train on this many windows of each epoch's shuffled order "
                  "(a different subset every epoch; 0 = all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--g-lr", t.g_learning_rate,
                  "Generator (and maps) Adam learning rate")
      ->capture_default_str();
  cmd->add_option("--map-lr-scale", t.map_learning_rate_scale,
                  "Maps' learning rate as a multiple of --g-lr")
      ->capture_default_str();
  cmd->add_option("--map-weight-decay", t.map_weight_decay,
                  "Maps' weight decay (L2)")
      ->capture_default_str();
  cmd->add_option("--d-lr", t.d_learning_rate,
                  "Discriminator Adam learning rate")
      ->capture_default_str();
  cmd->add_option("--g-clip", t.g_clip,
                  "Generator gradient-norm clip (0 = none)")
      ->capture_default_str();
  cmd->add_option("--d-clip", t.d_clip,
                  "Discriminator gradient-norm clip (0 = none)")
      ->capture_default_str();
  cmd->add_option("--seed", t.seed, "Random seed")->capture_default_str();
  cmd->add_option("--threads", t.threads, "LibTorch threads")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option(
         "--time-limit", t.time_limit_seconds,
         "Stop after the epoch that passes this many seconds (0 = none)")
      ->capture_default_str();
  cmd->add_flag("--resume", t.resume,
                "Continue from the run's saved state if there is one");
  cmd->add_option("--map-features", o->map_features,
                  "F_map (default: the model's)");
  cmd->add_option("--resnet-width", o->resnet_base_width,
                  "MapEncoder_R stem width (64 = ResNet18)");
  cmd->add_option("--best-k", o->best_k, "Variety loss samples (1 = plain L2)");
  cmd->add_option("--variety-per-agent", o->variety_per_agent,
                  "1: the variety loss keeps each agent's best sample; 0: "
                  "each window's (Social GAN's rule, default)")
      ->check(CLI::Range(0, 1));
  cmd->add_option("--variety-mean-weight", o->variety_mean_weight,
                  "With --best-k > 1: add this weight x the mean of the k "
                  "samples' L_traj to the variety loss (0 = Social GAN's)");
  cmd->add_option("--w-off-walkable", o->w_off_walkable,
                  "Weight of the off-walkable loss: every training sample's "
                  "points scored on the scene's labels (0 = off, the paper)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--off-walkable-sigma", o->off_walkable_sigma_px,
                  "Blur of the off-walkable penalty image, pixels (default 3)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--off-walkable-random-only", o->off_walkable_random_only,
                  "1: the off-walkable loss skips the mode (sample 0 with "
                  "--mode-first-sample 1)")
      ->check(CLI::Range(0, 1));
  cmd->add_option("--mode-first-sample", o->mode_first_sample,
                  "1: sample 0 of every prediction is the noise's mode (z = "
                  "0), the model's point prediction; 0: all samples random")
      ->check(CLI::Range(0, 1));
  cmd->add_option("--noise-dim", o->noise_dim,
                  "Size of the generator's noise z (default: the model's, 8; "
                  "0 = deterministic)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--noise-mix", o->noise_mix,
                  "global: one z per window (default); per-agent: one per "
                  "agent")
      ->check(CLI::IsMember({"global", "per-agent"}));
  cmd->add_option("--aux-patches", o->aux_patches_per_scene,
                  "Auxiliary-loss patches per scene and step");
  cmd->add_option("--residual-decoder", o->residual_decoder,
                  "1: decoder steps change the previous displacement and start "
                  "at constant velocity (default); 0: SGAN's absolute steps")
      ->check(CLI::Range(0, 1));
  cmd->add_option("--patch-jitter", o->patch_jitter_px,
                  "Training only: std (pixels) of the noise added to the "
                  "positions where the generator reads map patches (default: "
                  "the model's)");
  cmd->add_option("--val-samples", t.val_samples,
                  "Noise draws per validation window (validation errors are "
                  "the mean single-sample errors over them)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--select-best-of", t.select_best_of,
                  "Select the model (and stop early) by the validation "
                  "best-of-K ADE with this K (0 = the single-sample ADE; "
                  "default: best-k for a variety-trained model, else 0)");
  cmd->add_option("--map-init-std", o->map_init_std,
                  "Std of the maps' Gaussian initialisation (default: the "
                  "model's)");
  cmd->add_option("--patch-size", o->patch_size,
                  "Side (pixels) of the map patch the networks read at each "
                  "position (default: the model's, 10, the paper's)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--disjoint-splits", o->disjoint_splits,
               "Drop the training windows of pedestrians who also appear in "
               "a validation or test window (no pedestrian is both learned "
               "from and judged)");
  cmd->add_option("--patch-stride", o->patch_stride,
                  "Spacing (pixels) of the patch's samples: s > 1 reads the "
                  "same patch-size x patch-size samples over a window s times "
                  "as wide (default: the model's, 1, the paper's)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--decoder-map-read", o->decoder_map_read,
                "The decoder also reads the map at each predicted position, "
                "not only the encoder at the observed ones (not in the paper)");
  cmd->add_option("--map-predictor-grad", o->map_predictor_grad,
                  "Share of the predictor's gradient that reaches the maps (1 "
                  "= the paper; 0 = the maps learn from the auxiliary losses "
                  "only)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--ema-decay", t.ema_decay,
                  "Validate, select and save an exponential moving average "
                  "of the generator's weights with this decay per step (0 = "
                  "off; single process)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 0.9999));
  cmd->add_option("--w-score", o->w_score,
                  "Weight w4 of the adversarial term L_score (default: the "
                  "model's, 1)");
  cmd->add_option("--w-traj", o->w_traj,
                  "Weight w5 of L_traj (default: the model's, 0.1)");
  cmd->add_option("--traj-loss", o->traj_loss,
                  "L_traj: rel-l2 (SGAN's squared displacement errors, "
                  "default) or ade (mean position error, the metric)")
      ->check(CLI::IsMember({"rel-l2", "ade"}));
  cmd->add_option("--patience", t.patience,
                  "Stop when validation ADE has not improved for this many "
                  "epochs (0 = run all epochs)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--best-of", o->best_of,
                  "Samples for the best-of-K evaluation")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option(
      "--store", o->store_dir,
      "Publish the selected model into this checkpoint store (experiment: "
      "the ours-20v row when it is one of the rows, else ours)");
  return epochs;
}

int Fail(const std::string& message) {
  std::fprintf(stderr, "dcm-train: error: %s\n", message.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string allocator = dcm::TuneAllocatorForTensors();
  auto logger = spdlog::stderr_color_mt("trainer");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%H:%M:%S.%e] [%n] %v");
  spdlog::debug("{}", allocator);

  CLI::App app{"dcm-train: Deep Context Maps data, baselines and training"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "dcm-train 0.1.0");

  CLI::App* data = app.add_subcommand("data", "Inspect and render datasets");
  data->require_subcommand(1);
  dcm::trainer::DataSummaryOptions summary;
  CLI::App* summary_cmd = data->add_subcommand(
      "summary", "Per scene: pedestrians, frames, windows, samples, splits");
  AddSceneFlags(summary_cmd, &summary.scenes, /*data_root_required=*/true);
  AddProtocolFlags(summary_cmd, &summary.scenes);
  summary_cmd
      ->add_option("--json", summary.json_path,
                   "Write JSON to FILE ('-' prints JSON instead of the table)")
      ->expected(0, 1)
      ->default_str("-");
  summary_cmd->add_flag("--disjoint-splits", summary.disjoint_splits,
                        "Summarise the splits of train --disjoint-splits "
                        "(judged pedestrians removed from training)");

  dcm::trainer::DataSynthOptions synth;
  CLI::App* synth_cmd =
      data->add_subcommand("synth",
                           "Write a seeded synthetic scene with "
                           "location-specific behaviour (real formats)");
  synth_cmd
      ->add_option("--out", synth.out_dir,
                   "Output directory (gets scenes.json)")
      ->required();
  synth_cmd->add_option("--seed", synth.scene.seed, "Random seed")
      ->capture_default_str();
  synth_cmd->add_option("--name", synth.scene.name, "Scene name")
      ->capture_default_str();
  synth_cmd->add_option("--width", synth.scene.width, "Image width (px)")
      ->capture_default_str();
  synth_cmd->add_option("--height", synth.scene.height, "Image height (px)")
      ->capture_default_str();
  synth_cmd->add_option("--frames", synth.scene.num_frames, "Annotated frames")
      ->capture_default_str();
  synth_cmd
      ->add_option("--spawn-rate", synth.scene.spawn_rate,
                   "New agents per frame")
      ->capture_default_str();
  bool no_doorway = false, no_one_way = false, no_slow = false,
       no_kiosk = false, no_social = false;
  synth_cmd->add_flag("--no-doorway", no_doorway,
                      "Nobody turns into the doorway on the way");
  synth_cmd->add_flag("--no-one-way", no_one_way,
                      "The corridor is walked both ways");
  synth_cmd->add_flag("--no-slow-zone", no_slow,
                      "No zone where everyone slows down");
  synth_cmd->add_flag("--no-kiosk-side", no_kiosk,
                      "Routes pass the kiosk on either side");
  synth_cmd->add_flag("--no-social", no_social, "No social repulsion");

  dcm::trainer::DataRenderOptions render;
  CLI::App* render_cmd =
      data->add_subcommand("render",
                           "Write per scene PNGs of the tracks over the "
                           "reference image and the labels");
  AddSceneFlags(render_cmd, &render.scenes, /*data_root_required=*/true);
  render_cmd->add_option("--out", render.out_dir, "Output directory")
      ->required();
  render_cmd
      ->add_option("--label-margin", render.label_margin_px,
                   "Erosion of label regions in pixels")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  render_cmd
      ->add_option("--label-coverage", render.label_coverage,
                   "Fraction of label tiles kept, in [0, 1]")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));

  CLI::App* maps_cmd = app.add_subcommand("maps", "Build reference images");
  maps_cmd->require_subcommand(1);
  dcm::trainer::BackgroundCommandOptions background;
  CLI::App* background_cmd = maps_cmd->add_subcommand(
      "background",
      "Temporal-median reference image from a video or a folder of frames");
  auto* frames_opt = background_cmd
                         ->add_option("--frames", background.frames_dir,
                                      "Folder of frames (read in name order)")
                         ->check(CLI::ExistingDirectory);
  background_cmd->add_option("--video", background.video_path, "Video file")
      ->check(CLI::ExistingFile)
      ->excludes(frames_opt);
  background_cmd->add_option("--out", background.out_path, "Output PNG")
      ->required();
  background_cmd
      ->add_option("--max-frames", background.max_frames,
                   "Frames sampled evenly at most")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);

  dcm::trainer::EvalOptions eval;
  CLI::App* eval_cmd = app.add_subcommand(
      "eval",
      "Evaluate baselines and trained models: ADE / FDE in pixels");
  AddSceneFlags(eval_cmd, &eval.scenes, /*data_root_required=*/true);
  AddProtocolFlags(eval_cmd, &eval.scenes);
  eval_cmd
      ->add_option("--model", eval.models,
                   "Models (comma separated): linear, cv, linear-pykalman, "
                   "linear-paper, linear-fixed-mean")
      ->delimiter(',')
      ->capture_default_str();
  eval_cmd->add_option("--split", eval.split, "train, val or test")
      ->capture_default_str();
  eval_cmd
      ->add_option("--samples", eval.num_samples,
                   "Samples per window (K): Table I is best-of-K per agent; "
                   "the sample metrics (minADE/minFDE per agent and per "
                   "window, one-sample errors, KDE-NLL, spread) use all K")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  eval_cmd->add_option("--checkpoint", eval.checkpoints,
                       "Trained models to evaluate (comma separated): a run "
                       "directory's best/; without --model only these")
      ->delimiter(',');
  eval_cmd->add_flag("--zero-maps", eval.zero_maps,
                     "Evaluate the checkpoints with their maps set to zero");
  eval_cmd
      ->add_option("--select-on", eval.select_on,
                   "Keep the checkpoints' samples on walkable ground: of "
                   "--select-candidates draws per agent return the K with "
                   "the fewest points off it (sample 0 stays the mode); "
                   "'map' = the model's decoded map, 'labels' = the partial "
                   "label layers training sees, 'none' = off")
      ->capture_default_str()
      ->check(CLI::IsMember({"none", "map", "labels"}));
  eval_cmd
      ->add_option("--select-candidates", eval.select_candidates,
                   "Draws per agent that --select-on chooses from")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  eval_cmd
      ->add_option("--select-label-coverage", eval.select_label_coverage,
                   "Label coverage of --select-on labels (training's is "
                   "0.5; 1 = the full masks the evaluation scores against, "
                   "an oracle)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  eval_cmd
      ->add_option("--select-label-margin", eval.select_label_margin,
                   "Boundary margin (px) of --select-on labels (training's "
                   "is 3; 0 with coverage 1 = exactly the evaluation's masks)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  eval_cmd
      ->add_option("--seed", eval.seed,
                   "Seed of the checkpoints' noise draws (a run's own test "
                   "numbers come from its training --seed)")
      ->capture_default_str();
  eval_cmd->add_option("--json", eval.json_path,
                       "Write the results as JSON to FILE");
  eval_cmd->add_option("--markdown", eval.markdown_path,
                       "Write the table as Markdown to FILE");
  eval_cmd->add_option(
      "--plots", eval.plots_dir,
      "Write example predictions per scene and model (PNG) into DIR");

  dcm::trainer::TrainCommandOptions train;
  CLI::App* train_cmd = app.add_subcommand(
      "train",
      "Train one learned model (a paper row), evaluate it, publish it");
  AddSceneFlags(train_cmd, &train.scenes, /*data_root_required=*/true);
  AddProtocolFlags(train_cmd, &train.scenes);
  train_cmd->add_option(
      "--test-scene", train.test_scene,
      "With --protocol loo: the test scene (eth, hotel, univ, zara1, zara2); "
      "trains on its training recordings, tests on its unseen scene with an "
      "uploaded map and with that map zeroed");
  train_cmd
      ->add_option("--row", train.row,
                   "sgan, sgan-p, ours, ours-no-pooling, ours-no-labels")
      ->capture_default_str();
  train_cmd
      ->add_option("--out", train.train.out_dir,
                   "Run directory (state, best model, curves, pictures)")
      ->required();
  AddLearnedFlags(train_cmd, &train);
  dcm::trainer::DistributedFlags dist_flags;
  bool spawn = false;
  train_cmd->add_option("--world-size", dist_flags.world_size,
                        "Data-parallel ranks (docs/training.md; env "
                        "DCM_WORLD_SIZE, default 1)");
  train_cmd->add_option("--rank", dist_flags.rank,
                        "This process's rank (env DCM_RANK, default 0)");
  train_cmd->add_option("--dist-address", dist_flags.address,
                        "host:port where rank 0 serves the rendezvous (env "
                        "DCM_DIST_ADDRESS, default 127.0.0.1:29500)");
  train_cmd->add_flag("--spawn", spawn,
                      "Run --world-size ranks on this machine and wait");

  dcm::trainer::ExperimentOptions experiment;
  CLI::App* experiment_cmd = app.add_subcommand(
      "experiment",
      "The paper's Table I: baselines and learned rows, with pictures");
  AddSceneFlags(experiment_cmd, &experiment.scenes,
                /*data_root_required=*/false);
  AddProtocolFlags(experiment_cmd, &experiment.scenes);
  experiment_cmd->add_option("--out", experiment.out_dir, "Output directory")
      ->required();
  experiment_cmd->add_flag(
      "--quick", experiment.quick,
      "Train briefly on a synthetic scene (about a minute)");
  experiment_cmd
      ->add_option("--rows", experiment.rows, "Rows (comma separated)")
      ->delimiter(',')
      ->capture_default_str();
  experiment_cmd
      ->add_option("--synth-seed", experiment.synth_seed,
                   "Seed of the --quick scene")
      ->capture_default_str();
  CLI::Option* experiment_epochs =
      AddLearnedFlags(experiment_cmd, &experiment.learned);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return Fail(std::string(e.what()) + " (see --help)");
  }

  absl::Status status;
  try {
    if (summary_cmd->parsed()) status = dcm::trainer::RunDataSummary(summary);
    synth.scene.behaviours.doorway = !no_doorway;
    synth.scene.behaviours.one_way_corridor = !no_one_way;
    synth.scene.behaviours.slow_zone = !no_slow;
    synth.scene.behaviours.kiosk_south = !no_kiosk;
    synth.scene.behaviours.social = !no_social;
    if (synth_cmd->parsed()) status = dcm::trainer::RunDataSynth(synth);
    if (render_cmd->parsed()) status = dcm::trainer::RunDataRender(render);
    if (background_cmd->parsed())
      status = dcm::trainer::RunBackground(background);
    if (train_cmd->parsed() && spawn) {
      status = dcm::trainer::SpawnLocalRanks(
          dist_flags.world_size,
          dcm::trainer::ArgsForSpawnedRank({argv + 1, argv + argc}),
          dist_flags.address);
    } else if (train_cmd->parsed()) {
      auto dist = dcm::trainer::ResolveDistributedOptions(dist_flags);
      if (dist.ok()) {
        train.train.distributed = *dist;
        // Rank 0 speaks for the group.
        if (dist->rank != 0) spdlog::set_level(spdlog::level::warn);
        status = dcm::trainer::RunTrain(train);
      } else {
        status = dist.status();
      }
    }
    if (experiment_cmd->parsed()) {
      // --quick's short schedule unless the user set the epochs themselves.
      experiment.quick_keeps_learned = experiment_epochs->count() > 0;
      status = dcm::trainer::RunExperiment(experiment);
    }
    if (eval_cmd->parsed()) {
      if (eval_cmd->count("--model") == 0 && !eval.checkpoints.empty())
        eval.models.clear();
      status = dcm::trainer::RunEval(eval);
    }
  } catch (const std::exception& e) {
    return Fail(e.what());
  }
  if (!status.ok()) return Fail(std::string(status.message()));
  return 0;
}
