#include "record/robot_log.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/check.h"
#include "core/file_io.h"

namespace omla::record {

namespace {

std::vector<std::string> as_list(const nlohmann::json& v, const std::string& subject) {
  if (v.is_string()) return {v.get<std::string>()};
  OMLA_CHECK(v.is_array(), subject, "expected a column name or a list of names");
  std::vector<std::string> out;
  for (auto& x : v) {
    OMLA_CHECK(x.is_string(), subject, "expected column names");
    out.push_back(x.get<std::string>());
  }
  return out;
}

// A table of named numeric columns, one row per log line.
struct Table {
  std::vector<std::string> names;
  std::map<std::string, size_t> index;
  std::vector<std::vector<double>> rows;
  std::vector<int64_t> lines;  // source line of each row (1-based)
};

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool quoted = false;
  for (char c : line) {
    if (c == '"') quoted = !quoted;
    else if (c == ',' && !quoted) {
      out.push_back(cur);
      cur.clear();
    } else if (c != '\r') cur += c;
  }
  out.push_back(cur);
  for (auto& s : out) {
    size_t a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
    s = a == std::string::npos ? "" : s.substr(a, b - a + 1);
  }
  return out;
}

Table read_csv(const std::string& path, const std::string& text) {
  Table t;
  std::istringstream in(text);
  std::string line;
  int64_t no = 0;
  bool header = false;
  while (std::getline(in, line)) {
    ++no;
    if (line.empty() || line == "\r" || line[0] == '#') continue;
    auto cells = split_csv(line);
    if (!header) {
      t.names = cells;
      std::string twice;
      for (size_t i = 0; i < cells.size(); ++i)
        if (!t.index.emplace(cells[i], i).second && twice.find("'" + cells[i] + "'") == std::string::npos)
          twice += (twice.empty() ? "'" : ", '") + cells[i] + "'";
      // a repeated name would make one of the columns silently unreachable
      OMLA_CHECK(twice.empty(), path + ":" + std::to_string(no),
                 "the header names column(s) " << twice << " more than once");
      header = true;
      continue;
    }
    OMLA_CHECK(cells.size() == t.names.size(), path + ":" + std::to_string(no),
               "row has " << cells.size() << " cells, the header has " << t.names.size());
    std::vector<double> row(cells.size());
    for (size_t i = 0; i < cells.size(); ++i) {
      char* end = nullptr;
      row[i] = std::strtod(cells[i].c_str(), &end);
      if (cells[i].empty() || end == cells[i].c_str() || *end != '\0') row[i] = std::nan("");  // only an error if used
    }
    t.rows.push_back(row);
    t.lines.push_back(no);
  }
  OMLA_CHECK(header, path, "the robot log is empty (no header row)");
  return t;
}

Table read_jsonl(const std::string& path, const std::string& text) {
  Table t;
  std::istringstream in(text);
  std::string line;
  int64_t no = 0;
  auto col = [&](const std::string& name) {
    auto it = t.index.find(name);
    if (it != t.index.end()) return it->second;
    t.index[name] = t.names.size();
    t.names.push_back(name);
    for (auto& r : t.rows) r.push_back(std::nan(""));
    return t.names.size() - 1;
  };
  while (std::getline(in, line)) {
    ++no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const std::exception& e) {
      OMLA_FAIL(path + ":" + std::to_string(no), "not a JSON object: " << e.what());
    }
    OMLA_CHECK(j.is_object(), path + ":" + std::to_string(no), "each line must be a JSON object");
    std::vector<std::pair<size_t, double>> vals;
    for (auto& [k, v] : j.items()) {
      if (v.is_number()) vals.push_back({col(k), v.get<double>()});
      else if (v.is_array())
        for (size_t i = 0; i < v.size(); ++i)
          vals.push_back(
              {col(k + "[" + std::to_string(i) + "]"), v[i].is_number() ? v[i].get<double>() : std::nan("")});
    }
    std::vector<double> row(t.names.size(), std::nan(""));
    for (auto& [i, x] : vals) row[i] = x;
    t.rows.push_back(row);
    t.lines.push_back(no);
  }
  return t;
}

bool glob_match(const std::string& pat, const std::string& s) {
  auto star = pat.find('*');
  if (star == std::string::npos) return pat == s;
  std::string a = pat.substr(0, star), b = pat.substr(star + 1);
  return s.size() >= a.size() + b.size() && s.compare(0, a.size(), a) == 0 &&
         s.compare(s.size() - b.size(), b.size(), b) == 0;
}

// Trailing number of a column name for numeric ordering ("joint_10" after "joint_9").
long trailing_number(const std::string& s) {
  size_t e = s.size();
  while (e > 0 && !std::isdigit(static_cast<unsigned char>(s[e - 1]))) --e;
  size_t b = e;
  while (b > 0 && std::isdigit(static_cast<unsigned char>(s[b - 1]))) --b;
  return b == e ? -1 : std::atol(s.substr(b, e - b).c_str());
}

std::vector<size_t> resolve(const Table& t, const std::vector<std::string>& spec, const std::string& field,
                            const std::string& path, std::vector<std::string>& names) {
  std::vector<size_t> out;
  names.clear();
  auto exact = [&](const std::string& n) -> bool {
    auto it = t.index.find(n);
    if (it == t.index.end()) return false;
    out.push_back(it->second);
    names.push_back(n);
    return true;
  };
  if (spec.size() == 1) {
    const std::string& s = spec[0];
    if (exact(s)) return out;
    std::vector<std::string> found;
    if (s.find('*') != std::string::npos) {
      for (auto& n : t.names)
        if (glob_match(s, n)) found.push_back(n);
    } else {
      for (auto& n : t.names)
        if (n.rfind(s + "[", 0) == 0 || n.rfind(s + "_", 0) == 0) {
          std::string rest = n.substr(s.size() + 1);
          if (!rest.empty() && rest.back() == ']') rest.pop_back();
          if (!rest.empty() && std::all_of(rest.begin(), rest.end(), ::isdigit)) found.push_back(n);
        }
    }
    std::sort(found.begin(), found.end(),
              [](const std::string& a, const std::string& b) { return trailing_number(a) < trailing_number(b); });
    for (auto& n : found) exact(n);
    OMLA_CHECK(!out.empty(), path,
               "robot log has no column for field '" << field << "' (looked for '" << s << "', '" << s << "_<i>', '"
                                                     << s << "[<i>]'; give the names with a mapping file or --log-"
                                                     << field << ")");
    return out;
  }
  for (auto& s : spec) OMLA_CHECK(exact(s), path, "robot log has no column '" << s << "' (field " << field << ")");
  return out;
}

}  // namespace

RobotLogMapping RobotLogMapping::from_file(const std::string& path) {
  RobotLogMapping m;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_text_file(path));
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    OMLA_FAIL(path, "robot log mapping is not valid JSON: " << e.what());
  }
  OMLA_CHECK(j.is_object(), path, "robot log mapping must be a JSON object");
  for (auto& [k, v] : j.items()) {
    std::string subject = path + ": " + k;
    if (k == "timestamp") {
      OMLA_CHECK(v.is_string(), subject, "expected a column name");
      m.timestamp = v.get<std::string>();
    } else if (k == "joint") m.joint = as_list(v, subject);
    else if (k == "gripper") m.gripper = as_list(v, subject);
    else if (k == "action") m.action = as_list(v, subject);
    else if (k == "ee") m.ee = as_list(v, subject);
    else if (k == "time_scale") {
      OMLA_CHECK(v.is_number() && v.get<double>() > 0, subject, "time_scale must be a positive number");
      m.time_scale = v.get<double>();
    } else OMLA_FAIL(subject, "unknown mapping field (timestamp, joint, gripper, action, ee, time_scale)");
  }
  return m;
}

RobotLog read_robot_log(const std::string& path, const RobotLogMapping& m) {
  std::string text = read_text_file(path);
  bool jsonl =
      path.size() >= 6 && (path.substr(path.size() - 6) == ".jsonl" || path.substr(path.size() - 7) == ".ndjson");
  if (!jsonl && path.size() >= 5 && path.substr(path.size() - 5) == ".json") jsonl = true;
  Table t = jsonl ? read_jsonl(path, text) : read_csv(path, text);
  OMLA_CHECK(!t.rows.empty(), path, "the robot log has no rows");
  RobotLog log;
  log.path = path;
  std::vector<std::string> tn;
  size_t tc = resolve(t, {m.timestamp}, "timestamp", path, tn).at(0);
  auto jc = resolve(t, m.joint, "joint", path, log.joint_columns);
  auto gc = resolve(t, m.gripper, "gripper", path, log.gripper_columns);
  auto ac = resolve(t, m.action, "action", path, log.action_columns);
  std::vector<size_t> ec;
  if (!m.ee.empty()) ec = resolve(t, m.ee, "ee", path, log.ee_columns);
  log.joint_dim = int(jc.size());
  log.gripper_dim = int(gc.size());
  log.action_dim = int(ac.size());
  log.ee_dim = int(ec.size());
  auto get = [&](size_t r, size_t c) {
    double v = c < t.rows[r].size() ? t.rows[r][c] : std::nan("");
    OMLA_CHECK(std::isfinite(v), path + ":" + std::to_string(t.lines[r]),
               "column '" << t.names[c] << "' is missing or not a number");
    return v;
  };
  for (size_t r = 0; r < t.rows.size(); ++r) {
    double ts = get(r, tc) * m.time_scale;
    OMLA_CHECK(log.t.empty() || ts > log.t.back(), path + ":" + std::to_string(t.lines[r]),
               "timestamps are not increasing: " << ts << " s after " << log.t.back() << " s (column '" << t.names[tc]
                                                 << "')");
    log.t.push_back(ts);
    for (auto c : jc) log.joint.push_back(float(get(r, c)));
    for (auto c : gc) log.gripper.push_back(float(get(r, c)));
    for (auto c : ac) log.action.push_back(float(get(r, c)));
    for (auto c : ec) log.ee.push_back(float(get(r, c)));
  }
  return log;
}

void write_robot_log_csv(const std::string& path, const RobotLog& log) {
  std::ostringstream o;
  o.precision(17);
  o << "timestamp";
  for (int i = 0; i < log.joint_dim; ++i) o << ",joint_" << i;
  for (int i = 0; i < log.gripper_dim; ++i) o << ",gripper_" << i;
  for (int i = 0; i < log.action_dim; ++i) o << ",action_" << i;
  for (int i = 0; i < log.ee_dim; ++i) o << ",ee_" << i;
  o << "\n";
  for (size_t r = 0; r < log.t.size(); ++r) {
    o << log.t[r];
    for (int i = 0; i < log.joint_dim; ++i) o << "," << log.joint[r * size_t(log.joint_dim) + size_t(i)];
    for (int i = 0; i < log.gripper_dim; ++i) o << "," << log.gripper[r * size_t(log.gripper_dim) + size_t(i)];
    for (int i = 0; i < log.action_dim; ++i) o << "," << log.action[r * size_t(log.action_dim) + size_t(i)];
    for (int i = 0; i < log.ee_dim; ++i) o << "," << log.ee[r * size_t(log.ee_dim) + size_t(i)];
    o << "\n";
  }
  write_file_atomic(path, o.str());
}

}  // namespace omla::record
