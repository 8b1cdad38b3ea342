#pragma once
// The list of subcommands. One setup function per command file.

#include "pipeline/cli.h"

namespace seereach::cli {

void SetupValidateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupInfoCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupTriangulateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupSimCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupEvaluateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupImportCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupExportCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupBeliefCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupLabelCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupSampleCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupAuditCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupRunCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupMergeCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupSlurmCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupHarvestCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupDatasetCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupTrainCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupPolicyCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);
void SetupExperimentCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run);

// In the order `seereach help` lists them.
inline constexpr CommandSetup kCommands[] = {
    SetupValidateCommand, SetupInfoCommand,   SetupTriangulateCommand, SetupSimCommand,        SetupEvaluateCommand,
    SetupImportCommand,   SetupExportCommand, SetupBeliefCommand,      SetupLabelCommand,      SetupSampleCommand,
    SetupAuditCommand,    SetupRunCommand,    SetupMergeCommand,       SetupSlurmCommand,      SetupHarvestCommand,
    SetupDatasetCommand,  SetupTrainCommand,  SetupPolicyCommand,      SetupExperimentCommand,
};

}  // namespace seereach::cli
