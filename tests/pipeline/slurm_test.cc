// `seereach slurm` on a real single-node Slurm started by this test:
// munged, slurmctld and slurmd as root with a slurm.conf in a temporary
// directory (non-default ports, node name from `hostname`, CPUs and memory
// from `slurmd -C`). The generated submit script runs a 2-task array and
// the merge job that waits for it (afterok); the merged workspace must
// equal a local unsharded run byte for byte. The test stops exactly the
// daemons it started, by pid.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <random>
#include <regex>
#include <thread>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "tests/pipeline/run_test_support.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::OutputHashes;
using test_support::RunProcess;
using test_support::TempDir;

int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t length = sizeof(addr);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &length) != 0) {
    ::close(fd);
    return 0;
  }
  const int port = ntohs(addr.sin_port);
  ::close(fd);
  return port;
}

// The daemons of a one-node cluster, started in `dir` and stopped (by pid)
// when the object goes.
class SingleNodeSlurm {
 public:
  explicit SingleNodeSlurm(const fs::path& dir) : dir_(dir) {}
  ~SingleNodeSlurm() { Stop(); }

  // Returns an empty string when the cluster is up, else what went wrong.
  std::string Start() {
    for (const char* d : {"munge", "state", "spool", "log"}) fs::create_directories(dir_ / d);
    fs::permissions(dir_ / "munge", fs::perms::owner_all);
    const fs::path key = dir_ / "munge" / "munge.key";
    std::string bytes(1024, '\0');
    std::random_device random;
    for (char& c : bytes) c = static_cast<char>(random());
    AtomicWriteFile(key, bytes);
    fs::permissions(key, fs::perms::owner_read);
    const fs::path socket = dir_ / "munge" / "munge.socket";
    pids_.push_back(
        test_support::Spawn({"/usr/sbin/munged", "--foreground", "--force", "--socket=" + socket.string(),
                             "--key-file=" + key.string(), "--log-file=" + (dir_ / "log" / "munged.log").string(),
                             "--pid-file=" + (dir_ / "munge" / "munged.pid").string(),
                             "--seed-file=" + (dir_ / "munge" / "munged.seed").string()},
                            dir_ / "log" / "munged.out"));
    if (!WaitFor([&] { return fs::exists(socket); }, 20)) return "munged did not create its socket";

    const auto node = RunProcess({"/usr/sbin/slurmd", "-C"});
    std::smatch cpus, memory;
    if (!std::regex_search(node.stdout_text, cpus, std::regex("CPUs=([0-9]+)")) ||
        !std::regex_search(node.stdout_text, memory, std::regex("RealMemory=([0-9]+)"))) {
      return "cannot read `slurmd -C`: " + node.stdout_text + node.stderr_text;
    }
    char host[256] = {0};
    ::gethostname(host, sizeof(host) - 1);
    const fs::path conf = dir_ / "slurm.conf";
    std::ofstream(conf) << "ClusterName=seereachtest\n"
                        << "SlurmctldHost=" << host << "\n"
                        << "SlurmUser=root\nSlurmdUser=root\n"
                        << "SlurmctldPort=" << FreePort() << "\nSlurmdPort=" << FreePort() << "\n"
                        << "AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket=" << socket.string() << "\n"
                        << "StateSaveLocation=" << (dir_ / "state").string() << "\n"
                        << "SlurmdSpoolDir=" << (dir_ / "spool").string() << "\n"
                        << "SlurmctldPidFile=" << (dir_ / "slurmctld.pid").string() << "\n"
                        << "SlurmdPidFile=" << (dir_ / "slurmd.pid").string() << "\n"
                        << "SlurmctldLogFile=" << (dir_ / "log" / "slurmctld.log").string() << "\n"
                        << "SlurmdLogFile=" << (dir_ / "log" / "slurmd.log").string() << "\n"
                        << "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n"
                        << "SelectType=select/cons_tres\nSelectTypeParameters=CR_Core_Memory\n"
                        << "SchedulerType=sched/builtin\nJobCompType=jobcomp/none\n"
                        << "AccountingStorageType=accounting_storage/none\nJobAcctGatherType=jobacct_gather/none\n"
                        << "MpiDefault=none\nReturnToService=2\nMinJobAge=600\n"
                        << "NodeName=" << host << " CPUs=" << cpus[1] << " RealMemory=" << memory[1]
                        << " State=UNKNOWN\n"
                        << "PartitionName=seereach Nodes=" << host << " Default=YES MaxTime=INFINITE State=UP\n";
    ::setenv("SLURM_CONF", conf.c_str(), 1);
    pids_.push_back(test_support::Spawn({"/usr/sbin/slurmctld", "-D", "-i", "-c"}, dir_ / "log" / "slurmctld.out"));
    pids_.push_back(test_support::Spawn({"/usr/sbin/slurmd", "-D"}, dir_ / "log" / "slurmd.out"));
    if (!WaitFor([] { return RunProcess({"/usr/bin/sinfo", "-h", "-o", "%T"}).stdout_text.find("idle") == 0; }, 40)) {
      return "the node did not become idle; see " + (dir_ / "log").string();
    }
    return "";
  }

  void Stop() {
    // Reverse order: slurmd, slurmctld, munged.
    for (auto it = pids_.rbegin(); it != pids_.rend(); ++it) {
      ::kill(*it, SIGTERM);
      bool exited = WaitFor([&] { return ::waitpid(*it, nullptr, WNOHANG) == *it; }, 15);
      if (!exited) {
        ::kill(*it, SIGKILL);
        ::waitpid(*it, nullptr, 0);
      }
    }
    pids_.clear();
    ::unsetenv("SLURM_CONF");
  }

  template <typename F>
  static bool WaitFor(F&& ready, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (ready()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    return ready();
  }

 private:
  fs::path dir_;
  std::vector<pid_t> pids_;
};

std::string JobState(const std::string& job) {
  const auto r = RunProcess({"/usr/bin/scontrol", "show", "job", job});
  std::smatch m;
  if (std::regex_search(r.stdout_text, m, std::regex("JobState=([A-Z_]+)"))) {
    std::string state = m[1];
    if (std::regex_search(r.stdout_text, m, std::regex("Reason=(DependencyNeverSatisfied)"))) state += " " + m[1].str();
    return state;
  }
  return "UNKNOWN";
}

TEST(Slurm, ArrayAndDependentMergeOnASingleNodeClusterEqualALocalRun) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root: the test starts munged, slurmctld and slurmd itself";
  for (const char* tool : {"/usr/sbin/munged", "/usr/sbin/slurmctld", "/usr/sbin/slurmd", "/usr/bin/sbatch",
                           "/usr/bin/scontrol", "/usr/bin/sinfo"}) {
    if (!fs::exists(tool)) GTEST_SKIP() << tool << " is not installed (Debian packages slurm-wlm and munge)";
  }
  TempDir tmp("seereach-slurm");
  // slurmd runs the jobs as root in the submit directory; keep paths plain.
  const fs::path sessions = tmp.path() / "sessions";
  test_support::SimulateSessions(sessions, 4, 2, 3);
  const auto local = RunProcess({SEEREACH_BIN, "run", "--sessions-dir", sessions.string(), "--workspace",
                                 (tmp.path() / "local").string(), "--seed", "11", "--threads", "2", "--no-progress",
                                 "--set", "triangulate.fuse_depth=false", "--occluder-model", "lobed_polygon"});
  ASSERT_EQ(local.exit_code, 0) << local.stdout_text << local.stderr_text;

  const fs::path config = tmp.path() / "PIPELINE.yaml";
  std::ofstream(config)
      << "sessions_dir: sessions\nworkspace: cluster\nseed: 11\n"
      << "options:\n  triangulate:\n    fuse_depth: false\n  belief:\n    occluder_model: lobed_polygon\n"
      << "slurm:\n  job_name: seereach-test\n  cpus_per_task: 1\n  mem_mb: 400\n"
      << "  time: \"00:10:00\"\n  merge_cpus: 1\n  merge_mem_mb: 400\n  merge_time: \"00:10:00\"\n";
  const auto scripts = RunProcess(
      {SEEREACH_BIN, "slurm", "--config", config.string(), "--array", "2", "--out", (tmp.path() / "scripts").string()});
  ASSERT_EQ(scripts.exit_code, 0) << scripts.stderr_text;
  const std::string shard_script = ReadFileBytes(tmp.path() / "scripts" / "shard.sbatch");
  EXPECT_NE(shard_script.find("#SBATCH --array=1-2\n"), std::string::npos) << shard_script;
  EXPECT_NE(shard_script.find("#SBATCH --mem=400M\n"), std::string::npos) << shard_script;
  EXPECT_NE(ReadFileBytes(tmp.path() / "scripts" / "submit.sh").find("--dependency=afterok:"), std::string::npos);

  SingleNodeSlurm slurm(tmp.path() / "slurm");
  const std::string error = slurm.Start();
  ASSERT_TRUE(error.empty()) << error;

  const auto submit = RunProcess({"/bin/bash", (tmp.path() / "scripts" / "submit.sh").string()});
  ASSERT_EQ(submit.exit_code, 0) << submit.stdout_text << submit.stderr_text;
  std::ifstream ids(tmp.path() / "scripts" / "submitted_jobs.txt");
  std::string array_job, merge_job;
  ids >> array_job >> merge_job;
  ASSERT_FALSE(merge_job.empty()) << submit.stdout_text;
  // The merge job waits on the array.
  EXPECT_NE(
      RunProcess({"/usr/bin/scontrol", "show", "job", merge_job}).stdout_text.find("Dependency=afterok:" + array_job),
      std::string::npos);

  std::string state;
  const bool finished = SingleNodeSlurm::WaitFor(
      [&] {
        state = JobState(merge_job);
        return state == "COMPLETED" || state == "FAILED" || state == "CANCELLED" || state == "TIMEOUT" ||
               state.find("DependencyNeverSatisfied") != std::string::npos;
      },
      100);
  const fs::path logs = tmp.path() / "cluster" / "slurm";
  auto log = [&](const std::string& name) {
    return fs::exists(logs / name) ? ReadFileBytes(logs / name) : std::string();
  };
  ASSERT_TRUE(finished) << "merge job " << merge_job << " still " << state;
  ASSERT_EQ(state, "COMPLETED") << log("shard-1.out") << log("shard-2.out") << log("merge.out");
  for (int task = 1; task <= 2; ++task) {
    EXPECT_TRUE(fs::exists(tmp.path() / "cluster" / "shards" / std::to_string(task) / "run_manifest.json"));
  }
  EXPECT_EQ(OutputHashes(tmp.path() / "cluster"), OutputHashes(tmp.path() / "local")) << log("merge.out");
  EXPECT_NE(log("merge.out").find("merge: 4 sessions"), std::string::npos) << log("merge.out");

  if (!SEEREACH_HAS_TORCH)
    GTEST_SKIP() << "built without libtorch (SEEREACH_TORCH=OFF): the training half needs seereach-torch";
  // A 2-task data-parallel training job on the same cluster: `srun` gives
  // the ranks (SLURM_PROCID / SLURM_NTASKS), rank 0 hosts the rendezvous.
  // Its valid loss after 5 steps equals a single process on the same
  // global batch up to float reduction order.
  const fs::path dataset = tmp.path() / "smoke.h5";
  const auto built =
      RunProcess({SEEREACH_BIN, "dataset", "build", "--config",
                  std::string(SEEREACH_SOURCE_DIR) + "/experiments/smoke-dataset.yaml", "--out", dataset.string()});
  ASSERT_EQ(built.exit_code, 0) << built.stderr_text;
  const fs::path train_config = tmp.path() / "train.yaml";
  std::ofstream(train_config) << "dataset: " << dataset.string() << "\nseed: 3\nthreads: 1\n"
                              << "model: {variant: full, width: 0.25}\n"
                              << "train: {steps: 5, batch_size: 16, eval_every: 5, checkpoint_every: 5}\n";
  const auto single = RunProcess(
      {SEEREACH_BIN, "train", "--config", train_config.string(), "--out", (tmp.path() / "train-single").string()});
  ASSERT_EQ(single.exit_code, 0) << single.stderr_text;
  const fs::path job = tmp.path() / "train.sbatch";
  std::ofstream(job)
      << "#!/bin/bash\n#SBATCH --job-name=seereach-train\n#SBATCH --ntasks=2\n#SBATCH --cpus-per-task=1\n"
      << "#SBATCH --mem=3000M\n#SBATCH --time=00:10:00\n#SBATCH --output=" << (tmp.path() / "train.out").string()
      << "\nsrun " << SEEREACH_BIN << " train --config " << train_config.string() << " --out "
      << (tmp.path() / "train-slurm").string() << " --master-port " << FreePort() << "\n";
  const auto submitted = RunProcess({"/usr/bin/sbatch", "--parsable", job.string()});
  ASSERT_EQ(submitted.exit_code, 0) << submitted.stderr_text;
  const std::string train_job = submitted.stdout_text.substr(0, submitted.stdout_text.find_first_of(";\n"));
  const bool trained = SingleNodeSlurm::WaitFor(
      [&] {
        state = JobState(train_job);
        return state == "COMPLETED" || state == "FAILED" || state == "CANCELLED" || state == "TIMEOUT";
      },
      180);
  const std::string train_log = fs::exists(tmp.path() / "train.out") ? ReadFileBytes(tmp.path() / "train.out") : "";
  ASSERT_TRUE(trained) << "training job " << train_job << " still " << state;
  ASSERT_EQ(state, "COMPLETED") << train_log;
  EXPECT_EQ(ReadFileBytes(tmp.path() / "train-slurm" / "checkpoints" / "last"), "000005\n");
  auto valid_loss = [](const fs::path& run) {
    std::ifstream in(run / "metrics.jsonl");
    double loss = NAN;
    for (std::string line; std::getline(in, line);) {
      std::smatch m;
      if (line.find("\"split\":\"valid\"") != std::string::npos &&
          std::regex_search(line, m, std::regex("\"loss\":([-0-9.eE+]+)"))) {
        loss = std::stod(m[1]);
      }
    }
    return loss;
  };
  const double a = valid_loss(tmp.path() / "train-single");
  const double b = valid_loss(tmp.path() / "train-slurm");
  EXPECT_NEAR(a, b, 1e-4 * std::abs(a)) << train_log;
}

// `seereach dataset build --shard slurm` as a 3-task array into one work
// directory, then `dataset merge` in a job that waits for it: the file is
// the same bytes as a single-process build.
TEST(Slurm, DatasetArrayAndDependentMergeEqualASingleProcessBuild) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root: the test starts munged, slurmctld and slurmd itself";
  for (const char* tool : {"/usr/sbin/munged", "/usr/sbin/slurmctld", "/usr/sbin/slurmd", "/usr/bin/sbatch",
                           "/usr/bin/scontrol", "/usr/bin/sinfo"}) {
    if (!fs::exists(tool)) GTEST_SKIP() << tool << " is not installed (Debian packages slurm-wlm and munge)";
  }
  TempDir tmp("seereach-slurm-dataset");
  const fs::path config = tmp.path() / "dataset.yaml";
  std::ofstream(config) << "name: slurm\nseed: 5\ncultivars: [medium_leaf]\nscenes: {first_seed: 60, count: 5}\n"
                        << "episodes: {bunches_per_scene: 2, per_bunch: 2}\nobservation: {width: 24, height: 24}\n"
                        << "max_episode_s: 12\nexpert_budget_s: 10\n";
  const fs::path local = tmp.path() / "local.h5";
  const auto built =
      RunProcess({SEEREACH_BIN, "dataset", "build", "--config", config.string(), "--out", local.string()});
  ASSERT_EQ(built.exit_code, 0) << built.stderr_text;

  SingleNodeSlurm slurm(tmp.path() / "slurm");
  const std::string error = slurm.Start();
  ASSERT_TRUE(error.empty()) << error;
  const fs::path out = tmp.path() / "cluster.h5";
  const std::string build = std::string(SEEREACH_BIN) + " dataset build --config " + config.string() + " --out " +
                            out.string() + " --shard slurm";
  const auto array = RunProcess({"/usr/bin/sbatch", "--parsable", "--array=1-3", "--cpus-per-task=1", "--mem=400M",
                                 "--output=" + (tmp.path() / "shard-%a.out").string(), "--wrap", build});
  ASSERT_EQ(array.exit_code, 0) << array.stderr_text;
  const std::string array_job = array.stdout_text.substr(0, array.stdout_text.find_first_of(";\n"));
  const std::string merge_cmd =
      std::string(SEEREACH_BIN) + " dataset merge --config " + config.string() + " --out " + out.string();
  const auto merge =
      RunProcess({"/usr/bin/sbatch", "--parsable", "--dependency=afterok:" + array_job, "--cpus-per-task=1",
                  "--mem=400M", "--output=" + (tmp.path() / "merge.out").string(), "--wrap", merge_cmd});
  ASSERT_EQ(merge.exit_code, 0) << merge.stderr_text;
  const std::string merge_job = merge.stdout_text.substr(0, merge.stdout_text.find_first_of(";\n"));
  std::string state;
  const bool finished = SingleNodeSlurm::WaitFor(
      [&] {
        state = JobState(merge_job);
        return state == "COMPLETED" || state == "FAILED" || state == "CANCELLED" || state == "TIMEOUT" ||
               state.find("DependencyNeverSatisfied") != std::string::npos;
      },
      120);
  auto log = [&](const std::string& name) {
    return fs::exists(tmp.path() / name) ? ReadFileBytes(tmp.path() / name) : std::string();
  };
  ASSERT_TRUE(finished) << "merge job " << merge_job << " still " << state;
  ASSERT_EQ(state, "COMPLETED") << log("shard-1.out") << log("shard-2.out") << log("shard-3.out") << log("merge.out");
  EXPECT_NE(log("shard-2.out").find("2 parts built"), std::string::npos) << log("shard-2.out");
  EXPECT_EQ(ReadFileBytes(out), ReadFileBytes(local)) << log("merge.out");
  EXPECT_FALSE(fs::exists(tmp.path() / "cluster.h5.parts"));
}

}  // namespace
}  // namespace seereach
