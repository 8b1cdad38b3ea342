#pragma once
// One table per stage's options, the single place an option is spelled:
// its key in a pipeline configuration (options.STAGE.KEY), its
// command-line flag, type, unit, range and help, and how it reads and
// writes the field of the library's options struct. From the table come
// the subcommand's flags (pipeline/option_flags.h), `seereach run`'s stage
// defaults and the way its configuration sets the struct (run_stages.cc),
// the configuration schema's options (schemas/pipeline_config.schema.json
// must equal StageOptionsSchema; a test checks it) and
// `seereach help options`.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "labeling/audit.h"
#include "labeling/belief.h"
#include "labeling/sample_plan.h"
#include "labeling/soft_label.h"
#include "reconstruction/triangulate.h"

namespace seereach {

enum class OptionKind {
  kInteger,
  kNumber,
  kBoolean,
  kChoice,        // one of `choices`
  kNumberOrAuto,  // a number, or the string "auto"
};

struct OptionInfo {
  std::string key;  // under options.STAGE in a pipeline configuration
  // CLI11 names of the flag, e.g. "--loss-scale"; a boolean may add its
  // negation: "--refine-poses,!--fixed-poses".
  std::string flags;
  OptionKind kind = OptionKind::kNumber;
  std::string unit;  // "m", "px", "deg", "sigma", ... ("" for none)
  std::string help;
  std::optional<double> minimum;
  bool exclusive_minimum = false;
  std::optional<double> maximum;
  std::vector<std::string> choices;
  // null is a value: the library's own default (e.g. "the labels' band_eps").
  bool nullable = false;
  // A number that may be infinite: "inf" (a string in a configuration,
  // JSON having no infinity).
  bool infinity = false;

  // The flag's first long name ("--refine-poses").
  std::string PrimaryFlag() const;
};

// The JSON Schema property that a configuration value of `info` must match.
Json OptionSchema(const OptionInfo& info);
// Empty when `value` is a valid value of `info`, else why not (the same
// rules as OptionSchema, for values given on the command line).
std::string CheckOptionValue(const OptionInfo& info, const Json& value);
// A command-line value as JSON (YAML scalar rules, as `--set` reads it):
// "auto", numbers, true/false, null; throws UsageError naming `flag` if the
// text is not a valid value of `info`.
Json ParseOptionText(const OptionInfo& info, const std::string& text, const std::string& flag);

template <typename Options>
struct OptionField {
  OptionInfo info;
  std::function<Json(const Options&)> get;
  std::function<void(const Json&, Options*)> set;
};

template <typename Options>
class OptionTable {
 public:
  OptionTable(std::string stage, std::vector<OptionField<Options>> fields)
      : stage_(std::move(stage)), fields_(std::move(fields)) {}

  const std::string& stage() const { return stage_; }
  const std::vector<OptionField<Options>>& fields() const { return fields_; }

  std::vector<OptionInfo> Infos() const {
    std::vector<OptionInfo> infos;
    for (const OptionField<Options>& f : fields_) infos.push_back(f.info);
    return infos;
  }
  // Every key with its value in `options` (the library's defaults for Options{}).
  Json Values(const Options& options = Options{}) const {
    Json values = Json::object();
    for (const OptionField<Options>& f : fields_) values[f.info.key] = f.get(options);
    return values;
  }
  // Sets the fields named in `values` (keys of this table, values already
  // checked against OptionSchema).
  void Apply(const Json& values, Options* options) const {
    for (const OptionField<Options>& f : fields_) {
      if (values.contains(f.info.key)) f.set(values.at(f.info.key), options);
    }
  }

 private:
  std::string stage_;
  std::vector<OptionField<Options>> fields_;
};

// The run stages' options. The audit's table is over AuditOptions'
// report settings (its inputs and output come from the run).
const OptionTable<TriangulateOptions>& TriangulateOptionTable();
const OptionTable<BeliefOptions>& BeliefOptionTable();
const OptionTable<LabelOptions>& LabelOptionTable();
const OptionTable<SamplePlanOptions>& SampleOptionTable();
const OptionTable<AuditOptions>& AuditOptionTable();

// Every stage's options, without their struct: for help, the schema and tests.
struct StageOptionInfos {
  std::string stage;  // triangulate, belief, label, sample, audit (also the subcommand's name)
  std::vector<OptionInfo> options;
  Json defaults;  // every key with the library's default
};
const std::vector<StageOptionInfos>& AllStageOptions();

// {"type": "object", "additionalProperties": false, "properties": {KEY: OptionSchema}}
// per stage, keyed by stage: what the configuration schema's
// /properties/options/properties must be.
Json StageOptionsSchema();

// Flags of a stage's subcommand that have no configuration key, with why:
// they concern the command alone (`seereach run` decides them itself).
struct CommandOnlyFlag {
  std::string stage;
  std::string flag;
  std::string reason;
};
const std::vector<CommandOnlyFlag>& CommandOnlyFlags();

// schemas/pipeline_config.schema.json with its options made by
// StageOptionsSchema, as `seereach help options --schema` prints it (and
// the file holds it): short objects on one line.
std::string PipelineConfigSchemaText();

// `seereach help options [STAGE]`: per stage, every key with its flag,
// type, default, unit, range and help.
std::string StageOptionsText(const std::string& stage = "");

}  // namespace seereach
