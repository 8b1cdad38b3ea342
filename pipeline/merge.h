#pragma once
// `seereach merge`: combines the workspaces of the shards of one run
// (`seereach run --shard I/N`) into one workspace with the merged dataset,
// equal byte for byte to what one unsharded run writes.

#include <filesystem>
#include <vector>

#include "pipeline/run.h"

namespace seereach {

struct MergeOptions {
  std::vector<std::filesystem::path> shard_workspaces;
  std::filesystem::path workspace;  // the merged workspace (may hold the shards)
  int num_threads = 1;
  bool IsValid(std::string* error) const;
};

// Checks that the shards are the complete set 1..N of one run (same
// settings, every manifest complete, each session once; InputError
// otherwise), copies their session folders in (skipping folders already
// there with the same stamp), builds the dataset and writes the manifest.
RunSummary MergeShards(const MergeOptions& options);

// The shard workspaces `seereach slurm` uses: WORKSPACE/shards/1..N.
std::vector<std::filesystem::path> SlurmShardWorkspaces(const std::filesystem::path& workspace, int num_shards);

}  // namespace seereach
