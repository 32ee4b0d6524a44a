// Every tracing mode on every failure scene (tests/accuracy), against the f64 reference: one
// CSV row per (scene, mode) on stdout or --csv, and a table on stderr. Run it through
// tests/bench/speed_accuracy.sh, which also draws docs/speed_accuracy.png.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "tests/accuracy/accuracy_run.h"
#include "tests/accuracy/accuracy_scenes.h"
#include "tests/common/test_support.h"

namespace acc = mortar::raycast::accuracy;

int main(int argc, char** argv) {
  CLI::App app{"Speed against accuracy of every tracing mode on every failure scene"};
  std::string size = "bench", csv, scenes_arg, modes_arg;
  int repeats = 3;
  app.add_option("--size", size, "test (CTest's sizes) or bench (about 1M facets per scene)")
      ->check(CLI::IsMember({"test", "bench"}))
      ->capture_default_str();
  app.add_option("--repeats", repeats, "timed passes per mode; the median is kept")
      ->capture_default_str();
  app.add_option("--csv", csv, "write the CSV here (default: stdout)");
  app.add_option("--scenes", scenes_arg, "comma-separated scene names (default: all)");
  app.add_option("--modes", modes_arg, "comma-separated mode names (default: all)");
  CLI11_PARSE(app, argc, argv);

  const acc::SceneSize scene_size = size == "test" ? acc::SceneSize::kTest : acc::SceneSize::kBench;
  mortar::testing::TempDir dir;
  std::vector<std::string> only_scenes, only_modes;
  if (!scenes_arg.empty()) only_scenes = absl::StrSplit(scenes_arg, ',');
  if (!modes_arg.empty()) only_modes = absl::StrSplit(modes_arg, ',');
  auto wanted = [](const std::vector<std::string>& only, const std::string& name) {
    if (only.empty()) return true;
    for (const std::string& o : only) {
      if (o == name) return true;
    }
    return false;
  };

  std::ofstream file;
  if (!csv.empty()) file.open(csv);
  std::ostream& out = csv.empty() ? std::cout : file;
  out << acc::CsvHeader() << "\n";
  auto device = mortar::raycast::EmbreeDevice::Create();
  if (!device.ok()) {
    std::cerr << device.status() << "\n";
    return 1;
  }
  std::fprintf(stderr, "%-17s %-13s %8s %9s %9s %9s %9s %9s %8s %9s %9s %7s\n", "scene", "mode",
               "Mrays/s", "disagree", "wrong", "pos p50", "pos p99", "pos max", "leaks",
               "self+off", "self-raw", "B/facet");
  // One scene at a time: made, traced by the reference, then every mode.
  using Maker = acc::AccuracyScene (*)(acc::SceneSize, const std::string&);
  const std::vector<std::pair<std::string, Maker>> makers = {
      {"utm_camera", acc::UtmCamera},
      {"shared_edges", [](acc::SceneSize s, const std::string&) { return acc::SharedEdges(s); }},
      {"grazing", [](acc::SceneSize s, const std::string&) { return acc::Grazing(s); }},
      {"chunk_faces", acc::ChunkFaces},
      {"secondary", acc::Secondary},
      {"slivers", [](acc::SceneSize s, const std::string&) { return acc::Slivers(s); }},
      {"dense_vegetation",
       [](acc::SceneSize s, const std::string&) { return acc::DenseVegetation(s); }},
      {"clustered",
       [](acc::SceneSize s, const std::string&) { return acc::ClusteredVegetation(s); }},
      {"flyover", acc::Flyover},
  };
  for (const auto& [name, make] : makers) {
    if (!wanted(only_scenes, name)) continue;
    const acc::AccuracyScene scene = make(scene_size, dir.path());
    auto prepared = acc::Prepare(scene);
    if (!prepared.ok()) {
      std::cerr << name << ": " << prepared.status() << "\n";
      return 1;
    }
    // Every mode on the rays as given; on the flyover scene (f64 rays) the default mode also on
    // the same rays rounded to f32, as a client sending f32 sends them (mode "<name>-f32rays").
    std::vector<std::pair<acc::TracingMode, bool>> runs;
    for (const acc::TracingMode& mode : acc::AllModes()) runs.push_back({mode, false});
    if (name == "flyover") runs.push_back({acc::DefaultMode(), true});
    for (const auto& [mode, f32_rays] : runs) {
      if (!wanted(only_modes, mode.name)) continue;
      acc::MeasureOptions options;
      options.repeats = repeats;
      options.device = *device;
      options.f32_rays = f32_rays;
      auto f = acc::Measure(**prepared, mode, options);
      if (!f.ok()) {
        std::cerr << name << " / " << mode.name << ": " << f.status() << "\n";
        return 1;
      }
      out << acc::CsvRow(*f) << "\n";
      out.flush();
      if (name == "flyover") std::fprintf(stderr, "%s\n", acc::Describe(*f).c_str());
      std::fprintf(stderr, "%-17s %-13s %8.3f %9.2e %9.2e %9.2e %9.2e %9.2e %8zu %9.2e %9.2e %7.1f\n",
                   f->scene.c_str(), f->mode.c_str(), f->mrays_per_s, f->disagreement_rate(),
                   f->wrong_facet_rate(), f->position_error.p50, f->position_error.p99,
                   f->position_error.max, f->leaks, f->self_hit_offset_rate(),
                   f->self_hit_raw_rate(), f->bytes_per_facet);
    }
  }
  return 0;
}
