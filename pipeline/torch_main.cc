// `seereach-torch`: the whole CLI, with the libtorch commands run in process
// (pipeline/torch_commands.h).

#include "pipeline/cli.h"
#include "pipeline/torch_commands.h"

int main(int argc, char** argv) { return seereach::cli::Main(argc, argv, &seereach::cli::InProcessTorchCommands()); }
