#include "pipeline/slurm.h"

#include <sys/stat.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "pipeline/merge.h"
#include "pipeline/run.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

std::string SbatchHeader(const RunConfig& config, const std::string& job_name, const std::string& array, int cpus,
                         int mem_mb, const std::string& time_limit, const fs::path& log_file) {
  const SlurmConfig& s = config.slurm;
  std::string h = "#!/bin/bash\n";
  h += "#SBATCH --job-name=" + job_name + "\n";
  if (!array.empty()) h += "#SBATCH --array=" + array + "\n";
  h += "#SBATCH --cpus-per-task=" + std::to_string(cpus) + "\n";
  h += "#SBATCH --mem=" + std::to_string(mem_mb) + "M\n";
  h += "#SBATCH --time=" + time_limit + "\n";
  h += "#SBATCH --nodes=1\n#SBATCH --ntasks=1\n";
  if (!s.partition.empty()) h += "#SBATCH --partition=" + s.partition + "\n";
  if (!s.account.empty()) h += "#SBATCH --account=" + s.account + "\n";
  // sbatch does not quote #SBATCH lines: the log path must be a plain word.
  h += "#SBATCH --output=" + log_file.string() + "\n";
  for (const std::string& extra : s.sbatch_extra) h += "#SBATCH " + extra + "\n";
  h += "set -euo pipefail\n";
  for (const std::string& line : s.setup) h += line + "\n";
  return h;
}

void WriteExecutable(const fs::path& path, const std::string& text) {
  AtomicWriteFile(path, text);
  ::chmod(path.c_str(), 0755);
}

}  // namespace

bool SlurmOptions::IsValid(std::string* error) const {
  if (num_shards < 1) {
    *error = "--array must be at least 1";
    return false;
  }
  if (output_dir.empty()) {
    *error = "--out is required";
    return false;
  }
  return true;
}

std::string ShellQuote(const std::string& text) {
  std::string q = "'";
  for (char c : text) {
    if (c == '\'') q += "'\\''";
    else q.push_back(c);
  }
  return q + "'";
}

SlurmScripts WriteSlurmScripts(const RunConfig& config, const SlurmOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError(error);
  if (!config.IsValid(&error)) throw UsageError(error);
  if (config.shard.sharded()) throw UsageError("slurm: the configuration names a shard; the array makes the shards");
  EnabledStages(config);    // unknown stages are usage errors now, not on the cluster
  ResolveSessions(config);  // so are missing session directories
  const fs::path workspace = fs::absolute(config.workspace).lexically_normal();
  for (const std::string& word : {workspace.string(), fs::absolute(options.output_dir).string()}) {
    if (word.find_first_of(" \t\n'\"$`\\") != std::string::npos) {
      throw UsageError("slurm: paths with spaces or shell characters cannot go into #SBATCH lines: '" + word + "'");
    }
  }
  const std::string bin =
      config.slurm.seereach_bin.empty() ? fs::absolute(options.seereach_bin).string() : config.slurm.seereach_bin;
  const fs::path out = fs::absolute(options.output_dir).lexically_normal();
  const fs::path logs = workspace / "slurm";
  const std::string n = std::to_string(options.num_shards);
  const SlurmConfig& s = config.slurm;

  SlurmScripts scripts;
  scripts.config_file = out / "pipeline.yaml";
  scripts.shard_script = out / "shard.sbatch";
  scripts.merge_script = out / "merge.sbatch";
  scripts.submit_script = out / "submit.sh";

  Json document = config.document;
  document.erase("shard");
  document["workspace"] = workspace.string();
  const std::string config_q = ShellQuote(scripts.config_file.string());
  const std::string bin_q = ShellQuote(bin);

  // `sbatch --array=3 shard.sbatch` reruns one task: the command line wins over #SBATCH.
  std::string shard = SbatchHeader(config, s.job_name + "-shard", "1-" + n, s.cpus_per_task, s.mem_mb, s.time_limit,
                                   logs / "shard-%a.out");
  shard += "task=\"${SLURM_ARRAY_TASK_ID:?run this script with sbatch (job array)}\"\n";
  shard += "rc=0\n";
  shard += bin_q + " run --config " + config_q + " --shard \"${task}/" + n + "\" --workspace " +
           ShellQuote((workspace / "shards").string()) + "/\"${task}\" --threads \"${SLURM_CPUS_PER_TASK:-" +
           std::to_string(s.cpus_per_task) + "}\" --no-progress || rc=$?\n";
  shard +=
      "# 3: some sessions were rejected. That is recorded in the shard's manifest\n"
      "# and reported by the merge job, which must still run (afterok).\n";
  shard += "if [ \"$rc\" -eq 3 ]; then exit 0; fi\nexit \"$rc\"\n";

  std::string merge = SbatchHeader(config, s.job_name + "-merge", "", s.merge_cpus, s.merge_mem_mb, s.merge_time_limit,
                                   logs / "merge.out");
  merge += "exec " + bin_q + " merge --config " + config_q + " --shards " + n + " --threads \"${SLURM_CPUS_PER_TASK:-" +
           std::to_string(s.merge_cpus) + "}\"\n";

  std::string submit =
      "#!/bin/bash\n# Submits the shard array and the merge job that waits for it.\nset -euo pipefail\n";
  submit += "cd " + ShellQuote(out.string()) + "\n";
  submit += "mkdir -p " + ShellQuote(logs.string()) + "\n";
  submit += "array=$(sbatch --parsable shard.sbatch)\n";
  submit += "array=\"${array%%;*}\"  # --parsable prints JOBID or JOBID;CLUSTER\n";
  submit += "merge=$(sbatch --parsable --dependency=afterok:\"${array}\" merge.sbatch)\n";
  submit += "merge=\"${merge%%;*}\"\n";
  submit += "echo \"array job ${array} (" + n + " tasks), merge job ${merge}\"\n";
  submit += "echo \"${array} ${merge}\" > submitted_jobs.txt\n";

  fs::create_directories(out);
  WriteJsonFile(scripts.config_file, document);
  WriteExecutable(scripts.shard_script, shard);
  WriteExecutable(scripts.merge_script, merge);
  WriteExecutable(scripts.submit_script, submit);
  return scripts;
}

}  // namespace seereach
