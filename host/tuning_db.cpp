#include "host/tuning_db.hpp"

#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>

#include "host/device.hpp"
#include "host/file_lock.hpp"
#include "host/kernel_source.hpp"
#include "host/program_cache.hpp"
#include "host/tuning.hpp"

namespace waft {

namespace {

std::string slug(const std::string& s) {
  std::string out;
  for (char c : s) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9');
    if (ok)
      out += c;
    else if (!out.empty() && out.back() != '-')
      out += '-';
    if (out.size() >= 40) break;
  }
  while (!out.empty() && out.back() == '-') out.pop_back();
  return out.empty() ? "device" : out;
}

// Whether a stored value was measured against the heuristic its tuner has today ("" when the
// tuner names none: then every value counts).
bool measured_against(const nlohmann::json& value, const std::string& heuristic) {
  return heuristic.empty() ||
         (value.is_object() && value.value("heuristic", std::string()) == heuristic);
}

}  // namespace

std::string kernel_source_hash(const std::string& family) {
  static std::mutex m;
  static std::map<std::string, std::string> memo;
  std::lock_guard<std::mutex> lock(m);
  auto it = memo.find(family);
  if (it == memo.end()) it = memo.emplace(family, hex(fnv1a(kernel_source(family)))).first;
  return it->second;
}

std::string describe_choice(const nlohmann::json& v) {
  std::string what;
  if (v.contains("choice"))
    what = v.at("choice").get<std::string>();
  else if (v.contains("rows"))
    what = GemmTile{v.value("rows", 0), v.value("col_vectors", 0)}.str();
  else if (v.contains("queries"))
    what = std::to_string(v.value("queries", 0)) + "x" +
           std::to_string(16 * v.value("key_vectors", 0));
  else
    what = v.dump();
  char buf[160];
  if (v.contains("ms") && v.contains("heuristic_ms"))
    std::snprintf(buf, sizeof buf, " (%.3g ms; heuristic %s %.3g ms)", v.value("ms", 0.0),
                  v.value("heuristic", std::string("?")).c_str(), v.value("heuristic_ms", 0.0));
  else
    buf[0] = 0;
  what += buf;
  // The other candidates' times, where the tuner kept them (the Winograd entry).
  if (v.contains("candidates_ms") && v.at("candidates_ms").is_object()) {
    std::string all;
    for (auto it = v.at("candidates_ms").begin(); it != v.at("candidates_ms").end(); ++it) {
      if (!it.value().is_number()) continue;
      std::snprintf(buf, sizeof buf, "%s%s %.3g ms", all.empty() ? "" : ", ", it.key().c_str(),
                    it.value().get<double>());
      all += buf;
    }
    if (!all.empty()) what += " [measured: " + all + "]";
  }
  return what;
}

std::string device_hardware(const DeviceInfo& info) {
  // Not the clock: where Linux has no cpufreq driver, PoCL reports /proc/cpuinfo's current
  // "cpu MHz", which would change the key, and the tuning with it, from one process to the next.
  return std::to_string(info.compute_units) + " compute units, " +
         std::to_string(info.global_mem_cache_bytes / 1024) + " KiB cache";
}

bool tuning_table_matches(const nlohmann::json& table, const std::string& device_key,
                          const std::string& hardware) {
  if (!table.is_object() || table.value("device", std::string()) != device_key) return false;
  return !table.contains("hardware") || table.value("hardware", std::string()) == hardware;
}

TuningDb::TuningDb(const DeviceInfo& info, std::string cache_dir)
    : device_key_(info.name + " | " + info.platform_name + " | " + info.driver_version),
      hardware_(device_hardware(info)) {
  if (!cache_dir.empty())
    path_ = cache_dir + "/tuning/" + slug(info.name) + "-" +
            hex(fnv1a(device_key_ + " | " + hardware_)) + ".json";
  // WAFT_TUNE=force: measure everything again (what is measured replaces the stored choices):
  // find() then answers only what this process measured.
  force_ = tune_mode() == TuneMode::Force;
  budget_s_ = tune_budget_seconds();
  // Embedded tables for this device (all of them are read: they are small).
  for (const auto& t : embedded_tuning_tables()) {
    try {
      const nlohmann::json j = nlohmann::json::parse(t.json);
      if (!tuning_table_matches(j, device_key_, hardware_)) continue;
      for (const auto& [k, v] : j.at("entries").items()) embedded_[k] = v.at("value");
    } catch (const std::exception& e) {
      std::cerr << "waft: ignoring embedded tuning table " << t.name << ": " << e.what() << "\n";
    }
  }
  entries_ = load_file();
}

nlohmann::json TuningDb::load_file() const {
  if (path_.empty()) return nlohmann::json::object();
  std::ifstream f(path_);
  if (!f) return nlohmann::json::object();
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    if (!tuning_table_matches(j, device_key_, hardware_)) return nlohmann::json::object();
    return j.at("entries");
  } catch (const std::exception& e) {
    std::cerr << "waft: ignoring unreadable tuning cache " << path_ << " (" << e.what()
              << "); it will be measured again\n";
    return nlohmann::json::object();
  }
}

bool TuningDb::budget_allows(const std::string& what, size_t candidates) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (budget_s_ < 0) return true;
  // Once refused, always: every layer of a network, and every graph of this device, then takes
  // the same choice for a key in this process.
  if (budget_spent_) return false;
  const double estimate =
      charged_candidates_ ? spent_s_ / double(charged_candidates_) * double(candidates) : 0;
  if (budget_s_ > 0 && (charged_candidates_ == 0 || spent_s_ + estimate <= budget_s_)) return true;
  budget_spent_ = true;
  char buf[96];
  std::snprintf(buf, sizeof buf, "%.0f s (%.1f s measured, about %.1f s more for the next)",
                budget_s_, spent_s_, estimate);
  std::cerr << "waft: the first-use tuning budget, WAFT_TUNE_BUDGET=" << buf
            << ", is spent: " << what
            << " and the shapes after it keep the built-in heuristics in this process;"
            << " a later process measures them, or `waft-stereo tune` ahead of time\n";
  return false;
}

void TuningDb::charge(double seconds, size_t candidates) {
  std::lock_guard<std::mutex> lock(mutex_);
  spent_s_ += seconds;
  charged_candidates_ += candidates;
}

std::optional<nlohmann::json> TuningDb::find(const std::string& family, const std::string& key,
                                             const std::string& heuristic) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string k = family + " " + key;
  if (force_ && !measured_here_.count(k)) return std::nullopt;
  if (auto it = entries_.find(k); it != entries_.end()) {
    const nlohmann::json& e = *it;
    if (e.is_object() && e.value("source", std::string()) == kernel_source_hash(family) &&
        e.contains("value") && measured_against(e.at("value"), heuristic))
      return e.at("value");
  }
  if (auto it = embedded_.find(k); it != embedded_.end() && measured_against(*it, heuristic))
    return *it;
  return std::nullopt;
}

void TuningDb::store(const std::string& family, const std::string& key,
                     const nlohmann::json& value) {
  const std::string k = family + " " + key;
  const nlohmann::json entry = {{"source", kernel_source_hash(family)}, {"value", value}};
  // The file is read, merged and written under the cache's lock (update_shared_file): another
  // process tuning the same device then has its entries read before these are written, never
  // overwritten by them. The lock is taken before this object's mutex, so that find() in other
  // threads does not wait while another process holds the file.
  // Returns the merged entries (the file's, this object's, the new one).
  const auto merge = [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    nlohmann::json merged = load_file();
    for (const auto& [kk, v] : entries_.items())
      if (!merged.contains(kk)) merged[kk] = v;
    merged[k] = entry;
    measured_here_.insert(k);
    entries_ = merged;
    return merged;
  };
  if (path_.empty()) {
    merge();
    return;
  }
  try {
    update_shared_file(path_, [&] {
      const nlohmann::json doc = {
          {"device", device_key_}, {"hardware", hardware_}, {"entries", merge()}};
      return doc.dump(1) + "\n";
    });
  } catch (const std::exception& e) {
    std::cerr << "waft: cannot save the tuning cache " << path_ << " (" << e.what()
              << "); choices are kept for this process only\n";
  }
}

nlohmann::json TuningDb::entries(const Tuning* current) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto family_of = [](const std::string& k) { return k.substr(0, k.find(' ')); };
  const auto measured_against_current = [&](const std::string& k, const nlohmann::json& v) {
    return !current ||
           measured_against(v, current->heuristic_name(family_of(k), k.substr(k.find(' ') + 1)));
  };
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [k, v] : embedded_.items())
    if (measured_against_current(k, v)) out[k] = v;
  for (const auto& [k, e] : entries_.items()) {
    if (e.is_object() && e.value("source", std::string()) == kernel_source_hash(family_of(k)) &&
        e.contains("value") && measured_against_current(k, e.at("value")))
      out[k] = e.at("value");
  }
  return out;
}

}  // namespace waft
