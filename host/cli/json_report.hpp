// SPDX-License-Identifier: Apache-2.0
// Machine-readable output of the CLI (`--json` of bake, inspect, export and devices): the same facts as
// the text, as one JSON document on stdout (nlohmann/json). Numbers in the units of the text
// (mm², m, degrees, seconds); the configuration under the keys of its TOML and options.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sparkle/baker.hpp"
#include "sparkle/export.hpp"
#include "sparkle/lookup_check.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/opencl_runtime.hpp"

namespace sparkle::cli {

nlohmann::json config_json(const BakeConfig& config);
nlohmann::json devices_json(const std::vector<DeviceInfo>& devices);
// `seconds`: the bake's wall time, write included.
nlohmann::json bake_json(const std::string& output, const Lut& lut, const BakeReport& report, double seconds);
nlohmann::json inspect_json(const std::string& path, const Lut& lut);
// The export's summary: the folder, the files, each texture's storage and half-float errors.
nlohmann::json export_json(const ExportReport& report);
// The lookup check's percentiles per region and quantity.
nlohmann::json check_json(const std::string& path, const LookupCheck& check);

}  // namespace sparkle::cli
