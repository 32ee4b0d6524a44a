// mortar-query: sends rays from a file (or one --ray) to a running mortard and writes the hits
// or occlusion answers; `info` and `stats` print the server's SceneInfo and ServerStats as JSON;
// `render`, `skyview` and `sun` are the image and facet queries of commands.h.
#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include <cinttypes>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "client/client.h"
#include "client/ray_files.h"
#include "client/rpc_messages.h"
#include "client/tools/cli_options.h"
#include "client/tools/commands.h"
#include "client/tools/progress_bar.h"
#include "common/mutex_checks.h"

namespace mortar::client {
namespace {

constexpr size_t kBlockRays = 1 << 16;

constexpr char kExitCodesHelp[] =
    "Exit codes:\n"
    "  0  success\n"
    "  1  the output file could not be written\n"
    "  2  usage error or bad local input: bad options or --ray text, a missing or malformed\n"
    "     rays file, an unknown file extension\n"
    "  3  server or RPC error (unreachable, not serving, deadline, rejected rays); the\n"
    "     server's message is printed\n";

}  // namespace

int Fail(int code, const absl::Status& status) {
  const char* kind = code == kExitServerError   ? "server error"
                     : code == kExitWriteFailed ? "cannot write output"
                                                : "bad input";
  std::fprintf(stderr, "mortar-query: %s (%s): %s\n", kind,
               absl::StatusCodeToString(status.code()).c_str(),
               std::string(status.message()).c_str());
  return code;
}

int FileQueryExit(const absl::Status& status, bool source_failed, bool sink_failed) {
  if (status.ok()) return kExitOk;
  return Fail(source_failed ? kExitBadInput
              : sink_failed ? kExitWriteFailed
                            : kExitServerError,
              status);
}

namespace {

struct QueryArgs {
  std::string rays_path;
  std::string out_path;
  std::string ray_text;
  bool materials = false;           // intersect: the material column in the hits CSV
  std::vector<std::string> fields;  // intersect --fields: the hit fields asked for (none: all)
  uint32_t columns = kStandardHitColumns;  // of the hits file, from the two above
};

// `mask` when the client can use it (it tells hits from misses), else INVALID_ARGUMENT.
absl::StatusOr<uint32_t> ValidFields(uint32_t mask) {
  if (absl::Status s = ValidClientHitFields(mask); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("--fields: ", s.message()));
  }
  return mask;
}

// The scene's material names, or FAILED_PRECONDITION when `required` and it has none.
absl::StatusOr<std::vector<std::string>> MaterialNames(Client& client, bool required) {
  absl::StatusOr<v1::SceneInfo> info = client.GetSceneInfo();
  if (!info.ok()) return info.status();
  std::vector<std::string> names(info->materials().begin(), info->materials().end());
  if (required && names.empty()) {
    return absl::FailedPreconditionError(
        "--materials (or --fields material): the server's scene has no materials (its mesh is "
        "version 1)");
  }
  return names;
}

// Prints the answer for one --ray in words.
void PrintOne(const Ray& ray, const Hit& hit, const std::vector<std::string>& materials) {
  if (!hit.hit) {
    std::printf("miss\n");
    return;
  }
  std::printf("hit\n");
  std::printf("  t       %.17g\n", hit.t);
  std::printf("  facet   %" PRIu64 "\n", hit.facet);
  std::printf("  u, v    %.9g, %.9g\n", double{hit.u}, double{hit.v});
  std::printf("  normal  %.9g, %.9g, %.9g\n", double{hit.normal[0]}, double{hit.normal[1]},
              double{hit.normal[2]});
  std::printf("  point   %.17g, %.17g, %.17g\n", ray.origin[0] + hit.t * double{ray.dir[0]},
              ray.origin[1] + hit.t * double{ray.dir[1]},
              ray.origin[2] + hit.t * double{ray.dir[2]});
  if (!materials.empty()) {
    std::printf("  material %u (%s)\n", unsigned{hit.material},
                hit.material < materials.size() ? materials[hit.material].c_str() : "?");
  }
}

int RunOneRay(Client& client, bool occlusion, const std::string& text) {
  absl::StatusOr<Ray> ray = ParseRayText(text);
  if (!ray.ok()) {
    return Fail(kExitBadInput, absl::InvalidArgumentError(
                                   absl::StrCat("--ray '", text, "': ", ray.status().message())));
  }
  if (occlusion) {
    absl::StatusOr<std::vector<uint8_t>> occluded = client.Occluded({&*ray, 1});
    if (!occluded.ok()) return Fail(kExitServerError, occluded.status());
    std::printf("%s\n", (*occluded)[0] ? "occluded" : "not occluded");
    return kExitOk;
  }
  absl::StatusOr<std::vector<Hit>> hits = client.Intersect({&*ray, 1});
  if (!hits.ok()) return Fail(kExitServerError, hits.status());
  absl::StatusOr<std::vector<std::string>> materials = MaterialNames(client, false);
  if (!materials.ok()) return Fail(kExitServerError, materials.status());
  PrintOne(*ray, (*hits)[0], *materials);
  return kExitOk;
}

// Streams the rays file through the server into the output file, block by block.
int RunFile(Client& client, bool occlusion, const QueryArgs& args, ProgressBar& bar) {
  if (absl::StatusOr<FileFormat> f = FormatForPath(args.out_path, occlusion ? ".bin" : ".hits",
                                                   occlusion ? "occlusion" : "hits");
      !f.ok()) {
    return Fail(kExitBadInput, f.status());
  }
  absl::StatusOr<std::unique_ptr<RayReader>> reader = RayReader::Open(args.rays_path);
  if (!reader.ok()) return Fail(kExitBadInput, reader.status());
  bool source_failed = false, sink_failed = false;
  std::vector<Ray> block;
  RaySource next = [&]() -> absl::StatusOr<std::span<const Ray>> {
    absl::Status s = (*reader)->ReadBlock(kBlockRays, block);
    if (!s.ok()) {
      source_failed = true;
      return s;
    }
    return std::span<const Ray>(block);
  };
  const uint64_t total = (*reader)->count().value_or(0);
  absl::Status status;
  if (occlusion) {
    absl::StatusOr<std::unique_ptr<OcclusionWriter>> writer = CreateOcclusionWriter(args.out_path);
    if (!writer.ok()) return Fail(kExitWriteFailed, writer.status());
    status = client.OccludedBlocks(
        next,
        [&](std::span<const uint8_t> answers) {
          absl::Status s = (*writer)->Append(answers);
          sink_failed = !s.ok();
          return s;
        },
        total);
    if (status.ok()) status = (*writer)->Commit(), sink_failed = !status.ok();
  } else {
    if (args.columns & kHitMaterial) {
      absl::StatusOr<std::vector<std::string>> names = MaterialNames(client, true);
      if (!names.ok()) {
        return Fail(absl::IsFailedPrecondition(names.status()) ? kExitBadInput : kExitServerError,
                    names.status());
      }
    }
    absl::StatusOr<std::unique_ptr<HitWriter>> writer =
        CreateHitWriter(args.out_path, args.columns);
    if (!writer.ok()) {
      return Fail(absl::IsInvalidArgument(writer.status()) ? kExitBadInput : kExitWriteFailed,
                  writer.status());
    }
    status = client.IntersectBlocks(
        next,
        [&](std::span<const Hit> answers) {
          absl::Status s = (*writer)->Append(answers);
          sink_failed = !s.ok();
          return s;
        },
        total);
    if (status.ok()) status = (*writer)->Commit(), sink_failed = !status.ok();
  }
  bar.Finish();
  return FileQueryExit(status, source_failed, sink_failed);
}

int RunQuery(Client& client, bool occlusion, const QueryArgs& args, ProgressBar& bar) {
  if (!args.ray_text.empty()) return RunOneRay(client, occlusion, args.ray_text);
  if (args.rays_path.empty() || args.out_path.empty()) {
    std::fprintf(stderr, "mortar-query: give --rays FILE and --out FILE, or --ray\n");
    return kExitBadInput;
  }
  return RunFile(client, occlusion, args, bar);
}

// `message` as JSON with the proto's field names, zero fields included.
int PrintJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string json;
  if (auto s = google::protobuf::util::MessageToJsonString(message, &json, options); !s.ok()) {
    return Fail(kExitServerError, absl::InternalError(s.ToString()));
  }
  std::fputs(json.c_str(), stdout);
  if (json.empty() || json.back() != '\n') std::fputc('\n', stdout);
  return kExitOk;
}

int RunInfo(Client& client) {
  absl::StatusOr<v1::SceneInfo> info = client.GetSceneInfo();
  if (!info.ok()) return Fail(kExitServerError, info.status());
  return PrintJson(*info);
}

int RunStats(Client& client) {
  absl::StatusOr<v1::ServerStats> stats = client.GetStats();
  if (!stats.ok()) return Fail(kExitServerError, stats.status());
  return PrintJson(*stats);
}

// --stats: the server's statistics of the last call, after a success; returns `rc`.
int PrintTraceStats(const Client& client, int rc) {
  if (rc != kExitOk) return rc;
  const v1::TraceStats& s = client.last_stats();
  std::fprintf(stderr,
               "stats: rays %" PRIu64 ", chunk candidates %" PRIu64 ", chunk visits %" PRIu64
               ", rounds %u, ranks used %u, server %.6f s, sent in f64 %" PRIu64 "\n",
               s.rays(), s.chunk_candidates(), s.chunk_visits(), s.rounds(), s.ranks_used(),
               s.server_seconds(), client.last_f64_rays());
  return rc;
}

// --server into the options: one gateway as target (as before lists), several as targets.
absl::Status SetServers(const std::string& text, ClientOptions& options) {
  absl::StatusOr<std::vector<std::string>> servers = ParseServerList(text);
  if (!servers.ok()) return servers.status();
  options.target.clear();
  if (servers->size() == 1) {
    options.target = servers->front();
  } else {
    options.targets = std::move(*servers);
  }
  return absl::OkStatus();
}

void AddQueryOptions(CLI::App& sub, QueryArgs& args, const char* out_help) {
  CLI::Option* rays = sub.add_option("--rays", args.rays_path, "Rays file: .csv or .rays");
  CLI::Option* out = sub.add_option("--out", args.out_path, out_help);
  sub.add_option("--ray", args.ray_text,
                 "One ray 'ox,oy,oz,dx,dy,dz[,tnear,tfar]'; prints its result")
      ->excludes(rays)
      ->excludes(out);
}

int Main(int argc, char** argv) {
  CLI::App app{"Query a running mortard ray service.", "mortar-query"};
  app.footer(kExitCodesHelp);
  app.require_subcommand(1);
  app.fallthrough();
  ClientOptions options;
  std::string servers = "127.0.0.1:50051";
  double wait_seconds = 0;
  int progress_flag = 0;  // +1 --progress, -1 --no-progress, 0 when stderr is a terminal
  bool print_stats = false;
  app.add_option("--server", servers,
                 "Server address HOST:PORT, or a server's gateways HOST:PORT,HOST:PORT,... "
                 "(each message goes to the least loaded one; UNAVAILABLE moves it to another)")
      ->capture_default_str();
  app.add_option("--deadline", options.deadline_seconds,
                 "Deadline of each RPC in seconds (0: none)");
  std::string token_file;
  app.add_option("--tls-ca", options.tls_ca,
                 "TLS: verify the server's certificate against this CA (PEM); without it the "
                 "connection is plain");
  app.add_option("--tls-cert", options.tls_cert, "Mutual TLS: this client's certificate (PEM)");
  app.add_option("--tls-key", options.tls_key, "Mutual TLS: its private key (PEM)");
  app.add_option("--tls-server-name", options.tls_server_name,
                 "TLS: the name the server's certificate must carry, when not --server's host");
  app.add_option("--token-file", token_file,
                 "Send the first token of this file ('#' comments) as a bearer token "
                 "(MORTAR_TOKEN_FILE when not given)")
      ->envname("MORTAR_TOKEN_FILE");
  app.add_option("--wait", wait_seconds,
                 "Wait up to SECONDS for the server to report SERVING first (0: don't wait)");
  app.add_option("--max-rays-per-message", options.max_rays_per_message,
                 "Rays per RayBatch message (0: derive from the server's limits)");
  app.add_option("--in-flight", options.max_in_flight, "Messages streamed ahead of answers")
      ->check(CLI::PositiveNumber);
  app.add_flag("--progress,!--no-progress", progress_flag,
               "Force the progress bar on stderr on or off (default: on when stderr is a TTY)");
  app.add_flag("--stats", print_stats, "Print the server's trace statistics to stderr");
  bool f64_rays = false, f32_rays = false;
  CLI::Option* f64_flag = app.add_flag(
      "--f64-rays", f64_rays,
      "Send every ray's direction, tnear and tfar in f64 (RayBatch.directions_f64). Default: "
      "in f64 the messages f32 would round (rays from .csv, .rays version 2, cameras), else f32");
  app.add_flag("--f32-rays", f32_rays,
               "Round directions, tnear and tfar to f32 (48 bytes a ray; for servers older than "
               "FORMATS.md 5.1): a sensor 10 km out then lands about a millimetre off")
      ->excludes(f64_flag);

  QueryArgs query;
  CLI::App* intersect = app.add_subcommand("intersect", "Closest hit of every ray");
  AddQueryOptions(*intersect, query, "Hits file: .csv or .hits");
  intersect->add_flag("--materials", query.materials,
                      "Add the hit facet's material id as a last CSV column (-1 on a miss); the "
                      "scene must have materials (mortar-query info lists them)");
  intersect
      ->add_option("--fields", query.fields,
                   "Ask the server for these hit fields only (RayBatch.hit_fields), e.g. "
                   "--fields t,facet: 16 bytes a hit on the wire instead of 40; the CSV then has "
                   "the columns ray,hit and these (a .hits file needs every field)")
      ->delimiter(',');
  uint32_t max_hits = 8;
  CLI::App* intersect_all = app.add_subcommand(
      "intersect-all",
      "Every surface each ray crosses, nearest first (IntersectAll): a CSV of one line per hit, "
      "ray,k,t,facet,u,v,nx,ny,nz,more (k from 0; more = 1 on a ray's last line when it crosses "
      "more surfaces beyond --max-hits; rays without hits have no line)");
  AddQueryOptions(*intersect_all, query, "Hits file: .csv");
  intersect_all
      ->add_option("--max-hits", max_hits,
                   "Hits to report a ray, 1 to the server's max_hits (mortar-query info)")
      ->capture_default_str();
  intersect_all->add_flag("--materials", query.materials,
                          "Add each hit facet's material id as a CSV column");
  intersect_all
      ->add_option("--fields", query.fields,
                   "Ask the server for these hit fields only, e.g. --fields t,facet")
      ->delimiter(',');
  CLI::App* occluded =
      app.add_subcommand("occluded", "Whether each ray is blocked in [tnear, tfar]");
  AddQueryOptions(*occluded, query, "Occlusion file: .csv or .bin (one byte per ray)");
  CLI::App* info = app.add_subcommand("info", "Print the server's SceneInfo as JSON");
  CLI::App* server_stats = app.add_subcommand(
      "stats", "Print the server's counters (GetStats: rays and MPI traffic per rank) as JSON");
  CLI::App *skyview = nullptr, *sun = nullptr, *render = nullptr;
  const CommandRunner run_skyview = AddSkyviewCommand(app, skyview);
  const CommandRunner run_sun = AddSunCommand(app, sun);
  const CommandRunner run_render = AddRenderCommand(app, render);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? kExitOk : kExitBadInput;
  }

  const bool show_progress = progress_flag > 0 || (progress_flag == 0 && ::isatty(2));
  ProgressBar bar(show_progress && query.ray_text.empty() && !info->parsed() &&
                  !server_stats->parsed());
  // Facet queries count facets, not rays, on their bar.
  if (!skyview->parsed() && !sun->parsed()) {
    options.progress = [&bar](uint64_t done, uint64_t total) { bar.Update(done, total); };
  }
  if (!query.fields.empty()) {
    absl::StatusOr<uint32_t> mask = ParseHitFields(query.fields, "--fields");
    if (mask.ok()) mask = ValidFields(*mask);
    if (!mask.ok()) return Fail(kExitBadInput, mask.status());
    options.hit_fields = *mask;
    query.columns = *mask;
  }
  if (query.materials) query.columns |= kHitMaterial;
  options.ray_precision = f64_rays   ? RayPrecision::kF64
                          : f32_rays ? RayPrecision::kF32
                                     : RayPrecision::kAuto;
  if (absl::Status s = SetServers(servers, options); !s.ok()) return Fail(kExitBadInput, s);
  if (!token_file.empty()) {
    absl::StatusOr<std::string> token = ReadClientToken(token_file);
    if (!token.ok()) return Fail(kExitBadInput, token.status());
    options.token = std::move(*token);
  }
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  if (!client.ok()) return Fail(kExitBadInput, client.status());
  if (wait_seconds > 0) {
    if (absl::Status s = (*client)->WaitForServing(wait_seconds); !s.ok()) {
      return Fail(kExitServerError, s);
    }
  }
  if (info->parsed()) return RunInfo(**client);
  if (server_stats->parsed()) return RunStats(**client);
  auto stats = [&](int rc) { return print_stats ? PrintTraceStats(**client, rc) : rc; };
  if (skyview->parsed()) return stats(run_skyview(**client, bar));
  if (sun->parsed()) return stats(run_sun(**client, bar));
  if (render->parsed()) {
    const int rc = run_render(**client, bar);
    bar.Finish();
    return rc;
  }
  if (intersect_all->parsed()) {
    if (query.columns & kHitMaterial) {
      absl::StatusOr<std::vector<std::string>> names = MaterialNames(**client, true);
      if (!names.ok()) {
        return Fail(absl::IsFailedPrecondition(names.status()) ? kExitBadInput : kExitServerError,
                    names.status());
      }
    }
    return RunIntersectAll(
        **client, {query.rays_path, query.out_path, query.ray_text, max_hits, query.columns}, bar);
  }
  (void)intersect;
  return stats(RunQuery(**client, occluded->parsed(), query, bar));
}

}  // namespace
}  // namespace mortar::client

int main(int argc, char** argv) {
  // Abseil's lock-order graph is a debug check (common/mutex_checks.h): off, as in mortard.
  mortar::TurnOffMutexDeadlockDetection();
  return mortar::client::Main(argc, argv);
}
