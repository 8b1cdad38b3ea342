#include "core/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

namespace seereach {

void InitLogging() {
  static bool initialised = false;
  if (initialised) return;
  initialised = true;
  auto logger = spdlog::stderr_color_mt("seereach");
  logger->set_pattern("[%H:%M:%S.%e %^%l%$] %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::info);
}

bool SetLogLevel(const std::string& level) {
  InitLogging();
  const spdlog::level::level_enum parsed = spdlog::level::from_str(level);
  // from_str maps unknown names to "off"; only accept "off" when asked for.
  if (parsed == spdlog::level::off && level != "off") return false;
  spdlog::set_level(parsed);
  return true;
}

}  // namespace seereach
