// mortar-mesh: make, convert, inspect and check .mesh files (FORMATS.md §1).
//
//   mortar-mesh generate -o F.mesh [--grid G] [--tiles AxB] [--vegetation D] [--origin X,Y,Z]
//                        [--seed S] [--cell-size m] [--relief m] [--index-bytes 4|8] [--force]
//   mortar-mesh convert IN.(obj|ply|stl) -o OUT.mesh [--force]
//   mortar-mesh info F.mesh [--json]
//   mortar-mesh validate F.mesh
//
// Exit status: 0 success, 1 failure (bad input file, I/O), 2 usage error.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "mesh/convert.h"
#include "mesh/landscape.h"
#include "mesh/mesh_validate.h"
#include "mesh/mesh_writer.h"

namespace mortar::mesh {
namespace {

constexpr int kExitFailure = 1;
constexpr int kExitUsage = 2;

int Fail(const std::string& message, int code = kExitFailure) {
  std::cerr << "mortar-mesh: " << message << "\n";
  return code;
}

std::string Num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.15g", v);
  return buf;
}

// An unsigned decimal integer in [lo, hi]; CLI11 alone would wrap "-3" into a huge uint64.
CLI::Validator Integer(uint64_t lo, uint64_t hi) {
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        uint64_t v = 0;
        if (text.empty() || text.find_first_not_of("0123456789") != std::string::npos ||
            !absl::SimpleAtoi(text, &v) || v < lo || v > hi) {
          return absl::StrCat("expected an integer from ", lo, " to ", hi, ", got '", text, "'");
        }
        return "";
      },
      absl::StrCat("INT in [", lo, ", ", hi, "]"));
}

// A finite number above `lo` (or at least `lo` when `inclusive`).
CLI::Validator Number(double lo, bool inclusive) {
  return CLI::Validator(
      [lo, inclusive](std::string& text) -> std::string {
        double v = 0;
        if (!absl::SimpleAtod(text, &v) || !std::isfinite(v) || v < lo || (!inclusive && v == lo)) {
          return absl::StrCat("expected a number ", inclusive ? ">= " : "> ", Num(lo), ", got '",
                              text, "'");
        }
        return "";
      },
      absl::StrCat(inclusive ? "NUMBER >= " : "NUMBER > ", Num(lo)));
}

// "AxB" with positive integers (x or X).
bool ParseTiles(const std::string& text, uint64_t* a, uint64_t* b) {
  std::vector<std::string> parts = absl::StrSplit(text, absl::ByAnyChar("xX"));
  return parts.size() == 2 && absl::SimpleAtoi(parts[0], a) && absl::SimpleAtoi(parts[1], b) &&
         *a > 0 && *b > 0 && parts[0].find('-') == std::string::npos &&
         parts[1].find('-') == std::string::npos;
}

// "X,Y,Z" with three finite numbers.
bool ParseOrigin(const std::string& text, std::array<double, 3>* origin) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  if (parts.size() != 3) return false;
  for (int i = 0; i < 3; ++i) {
    if (!absl::SimpleAtod(parts[i], &(*origin)[i]) || !std::isfinite((*origin)[i])) return false;
  }
  return true;
}

// A one-line progress meter, only for a person watching a terminal.
std::function<void(double)> TerminalProgress(const std::string& label) {
  if (!::isatty(STDERR_FILENO)) return nullptr;
  return [label, last = -1](double fraction) mutable {
    const int percent = static_cast<int>(fraction * 100);
    if (percent == last) return;
    last = percent;
    std::fprintf(stderr, "\r%s: %3d%%%s", label.c_str(), percent, percent >= 100 ? "\n" : "");
    std::fflush(stderr);
  };
}

struct GenerateArgs {
  std::string output;
  std::string tiles = "1x1";
  std::string origin = "0,0,0";
  std::optional<double> relief;
  std::optional<uint32_t> index_bytes;
  bool force = false;
  LandscapeOptions options;
};

int RunGenerate(GenerateArgs& args) {
  LandscapeOptions& o = args.options;
  if (!ParseTiles(args.tiles, &o.tiles_x, &o.tiles_y)) {
    return Fail(absl::StrCat("generate: --tiles: expected AxB with positive integers, got '",
                             args.tiles, "'"),
                kExitUsage);
  }
  if (!ParseOrigin(args.origin, &o.origin)) {
    return Fail(absl::StrCat("generate: --origin: expected X,Y,Z with three finite numbers, got '",
                             args.origin, "'"),
                kExitUsage);
  }
  o.relief = args.relief;
  o.index_bytes = args.index_bytes;
  if (absl::Status st = CheckLandscapeOptions(o); !st.ok()) {
    return Fail(absl::StrCat("generate: ", st.message()), kExitUsage);
  }
  const LandscapeCounts c = CountLandscape(o);
  const auto start = std::chrono::steady_clock::now();
  absl::Status st =
      GenerateLandscape(o, args.output, args.force, TerminalProgress("generating " + args.output));
  if (!st.ok()) return Fail(std::string(st.message()));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  char timing[96];
  std::snprintf(timing, sizeof timing, "%.2f s, %.3g facets/s", seconds,
                seconds > 0 ? static_cast<double>(c.facets) / seconds : 0.0);
  std::cout << "wrote " << args.output << ": " << c.vertices << " vertices, " << c.facets
            << " facets (" << c.terrain_facets << " terrain, " << c.vegetation_facets
            << " vegetation in " << c.plants << " plants), " << (o.materials ? "4 materials, " : "")
            << c.index_bytes << "-byte indices, " << c.file_bytes << " bytes, " << timing << "\n";
  return 0;
}

int RunConvert(const std::string& input, const std::string& output, bool force) {
  std::error_code ec;
  if (!force && std::filesystem::exists(output, ec)) {
    return Fail(absl::StrCat(output, ": output exists (pass --force to replace it)"));
  }
  absl::StatusOr<MeshData> mesh = ReadForeignMesh(input);
  if (!mesh.ok()) return Fail(std::string(mesh.status().message()));
  for (const std::string& warning : mesh->warnings) std::cerr << "warning: " << warning << "\n";
  if (absl::Status st = WriteMesh(output, *mesh, force); !st.ok()) {
    return Fail(std::string(st.message()));
  }
  std::cout << "wrote " << output << ": " << mesh->vertex_count() << " vertices, "
            << mesh->facet_count() << " facets (from " << input << ")\n";
  return 0;
}

nlohmann::json BoxJson(const std::optional<BoundingBox>& box) {
  if (!box || box->empty()) return nullptr;
  return {box->min[0], box->min[1], box->min[2], box->max[0], box->max[1], box->max[2]};
}

std::string BoxText(const std::optional<BoundingBox>& box) {
  if (!box) return "(not computed)";
  if (box->empty()) return "(empty)";
  return absl::StrCat("[", Num(box->min[0]), ", ", Num(box->min[1]), ", ", Num(box->min[2]),
                      "] .. [", Num(box->max[0]), ", ", Num(box->max[1]), ", ", Num(box->max[2]),
                      "]");
}

template <typename T>
nlohmann::json OptJson(const std::optional<T>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

std::string OptText(const std::optional<uint64_t>& v) {
  return v ? std::to_string(*v) : std::string("not computed");
}

int RunInfo(const std::string& path, bool json) {
  MeshCheckOptions options;
  options.statistics = true;
  options.progress = TerminalProgress("reading " + path);
  absl::StatusOr<MeshStats> stats = CheckMesh(path, options);
  if (!stats.ok()) return Fail(std::string(stats.status().message()));
  const MeshStats& s = *stats;
  if (json) {
    nlohmann::json j = {{"path", s.path},
                        {"file_bytes", s.file_bytes},
                        {"index_bytes", s.index_bytes},
                        {"vertex_count", s.vertex_count},
                        {"facet_count", s.facet_count},
                        {"bytes_per_facet", s.bytes_per_facet()},
                        {"bbox", BoxJson(s.bbox)},
                        {"referenced_bbox", BoxJson(s.referenced_bbox)},
                        {"unreferenced_vertices", OptJson(s.unreferenced_vertices)},
                        {"degenerate_facets", OptJson(s.degenerate_facets)},
                        {"version", s.version}};
    nlohmann::json materials = nlohmann::json::array();
    for (size_t k = 0; k < s.material_names.size(); ++k) {
      materials.push_back({{"id", k}, {"name", s.material_names[k]},
                           {"facets", s.facets_per_material[k]}});
    }
    j["materials"] = materials;
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::cout << s.path << "\n"
            << "  file size        " << s.file_bytes << " bytes (" << Num(s.bytes_per_facet())
            << " bytes/facet)\n"
            << "  index width      " << s.index_bytes << " bytes\n"
            << "  vertices         " << s.vertex_count << " (" << OptText(s.unreferenced_vertices)
            << " unreferenced)\n"
            << "  facets           " << s.facet_count << " (" << OptText(s.degenerate_facets)
            << " degenerate)\n"
            << "  bbox             " << BoxText(s.bbox) << "\n"
            << "  referenced bbox  " << BoxText(s.referenced_bbox) << "\n"
            << "  version          " << s.version << "\n";
  if (s.material_names.empty()) {
    std::cout << "  materials        none\n";
  } else {
    std::cout << "  materials        " << s.material_names.size() << " (id name: facets)\n";
    for (size_t k = 0; k < s.material_names.size(); ++k) {
      std::cout << "    " << k << " " << s.material_names[k] << ": " << s.facets_per_material[k]
                << "\n";
    }
  }
  return 0;
}

int RunValidate(const std::string& path) {
  absl::StatusOr<MeshStats> stats = CheckMesh(path);
  if (!stats.ok()) return Fail(std::string(stats.status().message()));
  std::cout << "OK " << path << ": " << stats->vertex_count << " vertices, " << stats->facet_count
            << " facets, " << stats->index_bytes << "-byte indices, " << stats->file_bytes
            << " bytes\n";
  return 0;
}

int Main(int argc, char** argv) {
  CLI::App app{"Make, convert, inspect and check Mortar .mesh files."};
  app.require_subcommand(1);

  GenerateArgs gen;
  CLI::App* generate = app.add_subcommand("generate", "Write a synthetic landscape mesh.");
  generate->add_option("-o,--output", gen.output, "Output .mesh file")->required();
  generate->add_option("--grid", gen.options.grid, "Cells per tile side")
      ->check(Integer(1, uint64_t{1} << 20))
      ->capture_default_str();
  generate->add_option("--tiles", gen.tiles, "Tiles AxB; odd tiles are mirrored")
      ->capture_default_str();
  generate
      ->add_option("--vegetation", gen.options.vegetation,
                   "Mean vegetation facets per terrain facet (0 = none)")
      ->check(Number(0, true))
      ->capture_default_str();
  generate
      ->add_option("--forest-cover", gen.options.forest_cover,
                   "Fraction of the area in forest, in (0, 1]; small values pack the plants into "
                   "a few dense stands (clustered vegetation)")
      ->capture_default_str();
  generate->add_option("--origin", gen.origin, "World offset X,Y,Z in metres")
      ->capture_default_str();
  generate->add_option("--seed", gen.options.seed, "Random seed")
      ->check(Integer(0, UINT64_MAX))
      ->capture_default_str();
  generate->add_option("--cell-size", gen.options.cell_size, "Metres between grid vertices")
      ->check(Number(0, false))
      ->capture_default_str();
  generate->add_option("--relief", gen.relief, "Relief in metres (default 0.15 x tile width)")
      ->check(Number(0, true));
  generate->add_option("--index-bytes", gen.index_bytes, "Force 4- or 8-byte indices")
      ->check(CLI::IsMember({4, 8}));
  generate
      ->add_flag("--materials,!--no-materials", gen.options.materials,
                 "Per-facet materials soil, rock (slopes over 35 degrees), bark and leaf "
                 "(mesh version 2); --no-materials writes version 1")
      ->capture_default_str();
  generate->add_flag("--force", gen.force, "Replace an existing output file");

  std::string convert_in, convert_out;
  bool convert_force = false;
  CLI::App* convert = app.add_subcommand("convert", "Convert an OBJ, PLY or STL file to .mesh.");
  convert->add_option("input", convert_in, "Input .obj, .ply or .stl")->required();
  convert->add_option("-o,--output", convert_out, "Output .mesh file")->required();
  convert->add_flag("--force", convert_force, "Replace an existing output file");

  std::string info_path;
  bool info_json = false;
  CLI::App* info = app.add_subcommand("info", "Print a mesh's counts, sizes and bounding boxes.");
  info->add_option("mesh", info_path, "A .mesh file")->required();
  info->add_flag("--json", info_json, "Print JSON");

  std::string validate_path;
  CLI::App* validate = app.add_subcommand("validate", "Check a mesh file against FORMATS.md §1.");
  validate->add_option("mesh", validate_path, "A .mesh file")->required();

  // CLI11 would only say "A subcommand is required"; name the word it did not know.
  const std::string first = argc > 1 ? argv[1] : "";
  if (!first.empty() && first[0] != '-' && first != "generate" && first != "convert" &&
      first != "info" && first != "validate") {
    return Fail(absl::StrCat("unknown subcommand '", argv[1],
                             "' (expected generate, convert, info or validate; see --help)"),
                kExitUsage);
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitUsage;
  }
  if (generate->parsed()) return RunGenerate(gen);
  if (convert->parsed()) return RunConvert(convert_in, convert_out, convert_force);
  if (info->parsed()) return RunInfo(info_path, info_json);
  if (validate->parsed()) return RunValidate(validate_path);
  return kExitUsage;
}

}  // namespace
}  // namespace mortar::mesh

int main(int argc, char** argv) {
  try {
    return mortar::mesh::Main(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << "mortar-mesh: " << e.what() << "\n";
    return 1;
  }
}
