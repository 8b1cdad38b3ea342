// `seereach dataset build|info|show`: training datasets of expert episodes
// in HDF5 (dataset/dataset.h, docs/dataset-format.md).

#include <cstdio>
#include <tuple>

#include "dataset/dataset.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct DatasetCommandOptions {
  std::string config;
  std::string out;
  std::string file;
  std::string show_out;
  std::string work_dir;
  std::string shard;
  std::string sign_source;
  bool resume = false;
  bool keep_parts = false;
  int64_t demo = 1;
};

}  // namespace

void SetupDatasetCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<DatasetCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "dataset", "training datasets: expert harvest episodes with sign targets, in HDF5 (robomimic layout)");
  sub->require_subcommand(1);

  CLI::App* build = sub->add_subcommand("build", "build a dataset from DATASET.yaml (atomically)");
  build->add_option("--config", opts->config, "dataset configuration (experiments/smoke-dataset.yaml)")->required();
  build->add_option("--out", opts->out, "output HDF5 file")->required();
  build->add_option("--work-dir", opts->work_dir, "directory of the per-scene parts (default OUT.parts)");
  build->add_flag("--resume", opts->resume,
                  "continue an interrupted build: reuse the parts already in the work directory");
  build->add_option("--shard", opts->shard,
                    "I/N: build only the parts of scenes i with i % N == I and do not assemble (`slurm`: the Slurm "
                    "array task); then `dataset merge`");
  build->add_flag("--keep-parts", opts->keep_parts, "keep the work directory after assembling");
  build
      ->add_option("--sign-source", opts->sign_source,
                   "override the configuration's sign_source: truth (the simulator's physical sign) or "
                   "reconstruction (capture -> triangulate -> belief -> label on the episodes' views)")
      ->check(CLI::IsMember({"truth", "reconstruction"}));
  AddGlobalOptions(build, globals, /*with_seed=*/false);

  CLI::App* merge = sub->add_subcommand("merge", "assemble the dataset from the parts every shard built");
  merge->add_option("--config", opts->config, "the configuration the shards were built with")->required();
  merge->add_option("--out", opts->out, "output HDF5 file")->required();
  merge->add_option("--work-dir", opts->work_dir, "directory of the per-scene parts (default OUT.parts)");
  merge->add_flag("--keep-parts", opts->keep_parts, "keep the work directory after assembling");
  merge->add_option("--sign-source", opts->sign_source, "as given to the shards' builds")
      ->check(CLI::IsMember({"truth", "reconstruction"}));
  AddGlobalOptions(merge, globals, /*with_seed=*/false);

  CLI::App* info = sub->add_subcommand("info", "counts per split and sign class, in-band share, sizes");
  info->add_option("file", opts->file, "dataset HDF5 file")->required();
  AddGlobalOptions(info, globals, /*with_seed=*/false);

  CLI::App* show = sub->add_subcommand("show", "PNG frames and an HTML page of one demo");
  show->add_option("file", opts->file, "dataset HDF5 file")->required();
  show->add_option("--demo", opts->demo, "episode id (demo_N)")->required();
  show->add_option("--out", opts->show_out, "output directory (replaced atomically)")->required();
  AddGlobalOptions(show, globals, /*with_seed=*/false);

  sub->footer([build, merge, info, show]() {
    return "\n" + build->help() + "\n" + merge->help() + "\n" + info->help() + "\n" + show->help();
  });

  *run = [opts, globals, build, merge, info]() {
    if (build->parsed() || merge->parsed()) {
      dataset::DatasetBuildOptions o;
      o.config = dataset::LoadDatasetConfig(opts->config);
      if (!opts->sign_source.empty()) o.config.sign_source = opts->sign_source;
      o.config_file = opts->config;
      o.out_file = opts->out;
      o.work_dir = opts->work_dir;
      o.num_threads = ResolveThreads(globals->threads);
      o.resume = opts->resume;
      o.keep_parts = opts->keep_parts;
      if (!opts->shard.empty()) std::tie(o.shard_index, o.shard_count) = dataset::ParseShardSpec(opts->shard);
      const dataset::DatasetBuildSummary s = merge->parsed() ? dataset::MergeDatasetParts(o) : dataset::BuildDataset(o);
      if (s.assembled) {
        std::printf("%s\nwrote %s\n", s.ToText().c_str(), s.out_file.string().c_str());
      } else {
        std::printf("%s\nparts in %s\n", s.ToText().c_str(), o.EffectiveWorkDir().string().c_str());
      }
      return ExitCode::kSuccess;
    }
    if (info->parsed()) {
      std::printf("%s\n", dataset::ReadDatasetInfo(opts->file).ToText().c_str());
      return ExitCode::kSuccess;
    }
    dataset::ShowDemo(opts->file, opts->demo, opts->show_out);
    std::printf("wrote %s/index.html\n", opts->show_out.c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
