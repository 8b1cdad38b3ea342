// The stage option tables (pipeline/stage_options.h) against what the user
// reaches: every flag of a stage's subcommand has a configuration key (or a
// stated reason not to), every key has a flag, both set the same field to
// the same value, refuse the same values, and the configuration schema
// file is the one the tables make.

#include <algorithm>
#include <cmath>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/config_file.h"
#include "core/error.h"
#include "core/json.h"
#include "pipeline/commands.h"
#include "pipeline/option_flags.h"
#include "pipeline/run_config.h"
#include "pipeline/run_stages.h"
#include "pipeline/stage_options.h"

namespace seereach {
namespace {

// A value of `info` other than its default `d`, and within its range.
Json OtherValue(const OptionInfo& info, const Json& d) {
  switch (info.kind) {
    case OptionKind::kBoolean: return !d.get<bool>();
    case OptionKind::kChoice:
      for (const std::string& c : info.choices) {
        if (d.is_null() || c != d.get<std::string>()) return c;
      }
      break;
    case OptionKind::kInteger: {
      const int64_t base = d.is_null() ? static_cast<int64_t>(info.minimum.value_or(0)) : d.get<int64_t>();
      const int64_t v = info.maximum && base + 1 > *info.maximum ? base - 1 : base + 1;
      return v;
    }
    case OptionKind::kNumber:
    case OptionKind::kNumberOrAuto: {
      if (d.is_null() || d.is_string()) return info.minimum.value_or(0) + 0.25;
      const double v = d.get<double>();
      return info.maximum && v + 0.125 > *info.maximum ? v - 0.125 : v + 0.125;
    }
  }
  ADD_FAILURE() << info.key << ": no other value";
  return d;
}

// `value` as a person types it after the flag.
std::string FlagText(const Json& value) { return value.is_string() ? value.get<std::string>() : value.dump(); }

// A value `info` must refuse, with the start of the reason.
struct BadValue {
  std::string text;
  std::string reason;
};
std::optional<BadValue> RefusedValue(const OptionInfo& info) {
  if (info.kind == OptionKind::kChoice) return BadValue{"no_such_choice", "must be one of"};
  if (info.kind == OptionKind::kBoolean) return std::nullopt;
  auto text = [&](double v) {
    return info.kind == OptionKind::kInteger ? std::to_string(static_cast<int64_t>(v)) : std::to_string(v);
  };
  if (info.maximum) return BadValue{text(*info.maximum + 1), "must be at most"};
  if (info.minimum) return BadValue{text(*info.minimum - 1), "must be"};
  return std::nullopt;
}

std::vector<std::string> SplitNames(const std::string& flags) {
  std::vector<std::string> names;
  size_t start = 0;
  while (start <= flags.size()) {
    const size_t end = std::min(flags.find(',', start), flags.size());
    std::string name = flags.substr(start, end - start);
    if (!name.empty() && name[0] == '!') name = name.substr(1);
    names.push_back(name);
    start = end + 1;
  }
  return names;
}

// Sets one option through a table's flags, as the subcommand does, and
// returns the table's values afterwards.
template <typename Options>
Json ThroughFlag(const OptionTable<Options>& table, const std::string& flag, const std::string& text) {
  CLI::App app;
  const auto apply = cli::AddOptionFlags(&app, table);
  app.parse(std::vector<std::string>{text.empty() ? flag : flag + "=" + text});
  Options options;
  apply(&options);
  return table.Values(options);
}

// Sets one option through a pipeline configuration, as `seereach run` does.
template <typename Options>
Json ThroughConfig(const OptionTable<Options>& table, const std::string& key, const Json& value) {
  const RunConfig config = LoadRunConfig("", {{"/options/" + table.stage() + "/" + key, value, "test"}});
  Json effective = table.Values();
  for (const auto& [k, v] : config.stage_options.at(table.stage()).items()) effective[k] = v;
  Options options;
  table.Apply(effective, &options);
  return table.Values(options);
}

template <typename Options>
void CheckBothRoutes(const OptionTable<Options>& table) {
  const Json defaults = table.Values();
  for (const OptionField<Options>& field : table.fields()) {
    const OptionInfo& info = field.info;
    SCOPED_TRACE(table.stage() + "." + info.key);
    const Json value = OtherValue(info, defaults.at(info.key));
    Json expected = defaults;
    expected[info.key] = value;
    // A boolean flag is given bare (true) or as its negation (false).
    if (info.kind == OptionKind::kBoolean) {
      const std::vector<std::string> names = SplitNames(info.flags);
      const bool negated = info.flags.find('!') != std::string::npos;
      if (value.get<bool>()) {
        EXPECT_EQ(ThroughFlag(table, names.front(), ""), expected);
      } else {
        ASSERT_TRUE(negated) << "a boolean defaulting to true needs a negating flag";
        EXPECT_EQ(ThroughFlag(table, names.back(), ""), expected);
      }
    } else {
      EXPECT_EQ(ThroughFlag(table, info.PrimaryFlag(), FlagText(value)), expected);
    }
    EXPECT_EQ(ThroughConfig(table, info.key, value), expected);
    if (info.nullable) {
      Json with_null = defaults;
      with_null[info.key] = nullptr;
      EXPECT_EQ(ThroughConfig(table, info.key, nullptr), with_null);
    }
    // A value out of range is refused by both, the flag named.
    if (const auto bad = RefusedValue(info)) {
      try {
        ThroughFlag(table, info.PrimaryFlag(), bad->text);
        ADD_FAILURE() << "flag accepted '" << bad->text << "'";
      } catch (const UsageError& e) {
        EXPECT_NE(std::string(e.what()).find(info.PrimaryFlag() + " " + bad->reason), std::string::npos) << e.what();
      }
      try {
        ThroughConfig(table, info.key, ParseYamlScalar(bad->text));
        ADD_FAILURE() << "configuration accepted '" << bad->text << "'";
      } catch (const UsageError& e) {
        EXPECT_NE(std::string(e.what()).find("/options/" + table.stage() + "/" + info.key), std::string::npos)
            << e.what();
      }
    }
  }
}

TEST(StageOptions, FlagAndConfigurationSetTheSameFieldAndRefuseTheSameValues) {
  CheckBothRoutes(TriangulateOptionTable());
  CheckBothRoutes(BeliefOptionTable());
  CheckBothRoutes(LabelOptionTable());
  CheckBothRoutes(SampleOptionTable());
  CheckBothRoutes(AuditOptionTable());
}

TEST(StageOptions, InfinityIsTheStringInfOnBothRoutes) {
  const auto& table = TriangulateOptionTable();
  const Json by_flag = ThroughFlag(table, "--association-max-depth-m", "inf");
  EXPECT_EQ(by_flag.at("association_max_depth_m"), "inf");
  EXPECT_EQ(ThroughConfig(table, "association_max_depth_m", "inf"), by_flag);
  TriangulateOptions options;
  table.Apply(by_flag, &options);
  EXPECT_TRUE(std::isinf(options.association.max_depth_m));
  EXPECT_THROW(ThroughFlag(table, "--association-max-depth-m", "-inf"), UsageError);
  EXPECT_THROW(ThroughConfig(table, "association_max_depth_m", "infinite"), UsageError);
}

TEST(StageOptions, EveryFlagOfAStageCommandHasAKeyAndEveryKeyAFlag) {
  CLI::App app;
  cli::GlobalOptions globals;
  std::vector<cli::RunFunction> runs(std::size(cli::kCommands));
  for (size_t i = 0; i < std::size(cli::kCommands); ++i) cli::kCommands[i](app, &globals, &runs[i]);
  const std::set<std::string> global_flags = {"--help", "--log-level", "--threads", "--seed"};
  for (const StageOptionInfos& stage : AllStageOptions()) {
    SCOPED_TRACE(stage.stage);
    CLI::App* sub = app.get_subcommand(stage.stage);
    std::set<std::string> table_flags;
    for (const OptionInfo& info : stage.options) {
      for (const std::string& name : SplitNames(info.flags)) {
        table_flags.insert(name);
        EXPECT_NE(sub->get_option_no_throw(name), nullptr) << info.key << ": no flag " << name;
      }
    }
    std::set<std::string> command_only;
    for (const CommandOnlyFlag& f : CommandOnlyFlags()) {
      if (f.stage == stage.stage) command_only.insert(f.flag);
      EXPECT_FALSE(f.reason.empty());
    }
    for (const CLI::Option* option : sub->get_options()) {
      for (const std::string& name : option->get_lnames()) {
        const std::string flag = "--" + name;
        if (global_flags.count(flag)) continue;
        EXPECT_TRUE(table_flags.count(flag) || command_only.count(flag))
            << flag << " is reachable on the command line but has no configuration key nor a stated reason";
        EXPECT_FALSE(table_flags.count(flag) && command_only.count(flag)) << flag;
      }
    }
    // Every key is a key of `seereach run`'s stage, with the table's default.
    const StageDefinition* definition = FindSessionStage(stage.stage);
    const Json run_defaults = definition ? definition->default_options : AuditDefaultOptions();
    std::set<std::string> keys, run_keys;
    for (const OptionInfo& info : stage.options) keys.insert(info.key);
    for (const auto& [key, value] : run_defaults.items()) run_keys.insert(key);
    EXPECT_EQ(keys, run_keys);
  }
}

TEST(StageOptions, TheSchemaFileIsTheOneTheTablesMake) {
  const Json schema = Json::parse(EmbeddedSchemaText("pipeline_config.schema.json"));
  EXPECT_EQ(schema.at("properties").at("options").at("properties"), StageOptionsSchema())
      << "regenerate: seereach help options --schema > schemas/pipeline_config.schema.json";
  EXPECT_EQ(Json::parse(PipelineConfigSchemaText()), schema);
  // Every stage's defaults pass it.
  for (const StageDefinition& stage : SessionStages()) {
    const Json document{{"options", {{stage.name, stage.default_options}}}};
    EXPECT_TRUE(ValidateJsonSchema(document, "pipeline_config.schema.json", "defaults").empty()) << stage.name;
  }
  const Json audit{{"options", {{"audit", AuditDefaultOptions()}}}};
  EXPECT_TRUE(ValidateJsonSchema(audit, "pipeline_config.schema.json", "defaults").empty());
}

TEST(StageOptions, HelpListsEveryKeyWithItsFlagAndDefault) {
  const std::string text = StageOptionsText();
  for (const StageOptionInfos& stage : AllStageOptions()) {
    EXPECT_NE(text.find("options." + stage.stage + " "), std::string::npos) << stage.stage;
    for (const OptionInfo& info : stage.options) {
      EXPECT_NE(text.find("  " + info.key + "  " + info.flags + "\n"), std::string::npos) << info.key;
    }
  }
  EXPECT_NE(StageOptionsText("belief").find("samples  --samples\n      integer, default 2048, >= 1"),
            std::string::npos);
  EXPECT_THROW(StageOptionsText("nosuch"), UsageError);
}

}  // namespace
}  // namespace seereach
