#pragma once
// A stage's option table (pipeline/stage_options.h) as the flags of its
// subcommand: the same names, help, defaults and value rules as the
// pipeline configuration.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "pipeline/stage_options.h"

namespace seereach::cli {

// CLI11's style: INT, FLOAT, {a,b,c}.
inline std::string TypeName(const OptionInfo& info) {
  std::string name;
  switch (info.kind) {
    case OptionKind::kInteger: name = "INT"; break;
    case OptionKind::kNumber: name = "FLOAT"; break;
    case OptionKind::kNumberOrAuto: name = "FLOAT|auto"; break;
    case OptionKind::kBoolean: break;
    case OptionKind::kChoice:
      for (const std::string& c : info.choices) name += (name.empty() ? "{" : ",") + c;
      name += "}";
      break;
  }
  if (info.infinity) name += "|inf";
  return info.nullable ? name + "|null" : name;
}

// Adds one flag per option of `table` to `sub`, each showing its default
// and its configuration key. The returned function sets, on an options
// struct, the options whose flags were given; a value the configuration
// schema would refuse is a UsageError naming the flag.
template <typename Options>
std::function<void(Options*)> AddOptionFlags(CLI::App* sub, const OptionTable<Options>& table) {
  struct Flag {
    const OptionField<Options>* field;
    CLI::Option* option;
    std::shared_ptr<std::string> text;  // non-boolean options
    std::shared_ptr<bool> value;        // boolean options
  };
  std::vector<Flag> flags;
  const Json defaults = table.Values();
  for (const OptionField<Options>& field : table.fields()) {
    const OptionInfo& info = field.info;
    const Json& value = defaults.at(info.key);
    const std::string help = info.help + " (key " + table.stage() + "." + info.key + ")";
    Flag flag{&field, nullptr, std::make_shared<std::string>(), std::make_shared<bool>(false)};
    if (info.kind == OptionKind::kBoolean) {
      *flag.value = value.get<bool>();
      flag.option = sub->add_flag(info.flags, *flag.value, help);
    } else {
      flag.option = sub->add_option(info.flags, *flag.text, help)->type_name(TypeName(info));
      if (!value.is_null()) flag.option->default_str(value.is_string() ? value.get<std::string>() : value.dump());
    }
    flags.push_back(std::move(flag));
  }
  return [flags](Options* options) {
    for (const Flag& flag : flags) {
      if (flag.option->count() == 0) continue;
      const OptionInfo& info = flag.field->info;
      const Json value =
          info.kind == OptionKind::kBoolean ? Json(*flag.value) : ParseOptionText(info, *flag.text, info.PrimaryFlag());
      flag.field->set(value, options);
    }
  };
}

}  // namespace seereach::cli
