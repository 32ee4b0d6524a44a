// `mortar-query render`: a camera image of the scene (pinhole, fisheye or orthographic), traced on
// the server (TraceCamera) or, with --via-rays, sent as rays: Lambert shading, depth, a false
// colour per facet or a colour per material, and optionally the facet id of every pixel (the
// Sensor Engine's real input).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/ray_files.h"
#include "client/tools/cli_options.h"
#include "client/tools/commands.h"
#include "client/tools/png_image.h"
#include "common/camera.h"

namespace mortar::client {
namespace {

constexpr char kIdsMagic[8] = {'M', 'O', 'R', 'T', 'P', 'I', 'D', 'S'};
constexpr double kAmbient = 0.15;
constexpr char kRenderHelp[] =
    "Render a camera view to PNG, traced on the server (TraceCamera) unless --via-rays. --ids "
    "writes the facet id of every pixel: magic "
    "MORTPIDS, u32 version 1, u32 width, u32 height, u32 0, then width*height u64 ids "
    "row-major from the top-left (2^64-1 = sky), little-endian";

struct RenderArgs {
  std::vector<double> eye, look_at, up = {0, 0, 1}, sun = {0.4, 0.3, 0.85};
  std::string camera = "pinhole";
  double fov = 60;
  double ortho_width = 0;
  bool jitter = false;
  uint64_t jitter_seed = 0;
  bool via_rays = false;
  uint32_t rows_per_message = 0;
  std::string size = "800x600";
  std::string out;
  std::string ids;
  std::string mode = "shade";
};

absl::StatusOr<std::pair<uint32_t, uint32_t>> ParseSize(const std::string& s) {
  const std::vector<std::string> parts = absl::StrSplit(s, 'x');
  uint32_t w = 0, h = 0;
  if (parts.size() != 2 || !absl::SimpleAtoi(parts[0], &w) || !absl::SimpleAtoi(parts[1], &h) ||
      w == 0 || h == 0 || uint64_t{w} * h > (uint64_t{1} << 26)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--size '", s, "': give WxH, e.g. 1920x1080 (at most 2^26 pixels)"));
  }
  return std::make_pair(w, h);
}

std::array<double, 3> Vec3(const std::vector<double>& v) { return {v[0], v[1], v[2]}; }

// A stable, well-spread colour per facet id (SplitMix64 finaliser), never too dark.
void FacetColour(uint64_t id, uint8_t* rgb) {
  uint64_t z = id + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  for (int c = 0; c < 3; ++c) rgb[c] = static_cast<uint8_t>(48 + ((z >> (16 * c)) & 0xFF) * 207 / 255);
}

// A material's colour: the generator's four by name (soil, rock, bark, leaf), any other a stable
// colour from its id.
std::array<uint8_t, 3> MaterialColour(uint32_t id, const std::string& name) {
  if (name == "soil") return {150, 112, 72};
  if (name == "rock") return {150, 150, 155};
  if (name == "bark") return {95, 62, 38};
  if (name == "leaf") return {70, 150, 55};
  std::array<uint8_t, 3> rgb{};
  FacetColour(uint64_t{id} * 0x2545F4914F6CDD1Dull + 1, rgb.data());
  return rgb;
}

// Sky for a miss: lighter at the horizon, deeper overhead.
void Sky(const Ray& r, uint8_t* rgb) {
  const double up = std::clamp(double{r.dir[2]}, 0.0, 1.0);
  rgb[0] = static_cast<uint8_t>(170 - 90 * up);
  rgb[1] = static_cast<uint8_t>(205 - 70 * up);
  rgb[2] = static_cast<uint8_t>(240 - 20 * up);
}

absl::Status WriteIds(const std::string& path, uint32_t width, uint32_t height,
                      const std::vector<uint64_t>& ids) {
  absl::StatusOr<std::unique_ptr<AtomicFile>> f = AtomicFile::Create(path);
  if (!f.ok()) return f.status();
  const uint32_t head[4] = {1, width, height, 0};  // version, width, height, reserved
  if (absl::Status s = (*f)->Write(kIdsMagic, sizeof(kIdsMagic)); !s.ok()) return s;
  if (absl::Status s = (*f)->Write(head, sizeof(head)); !s.ok()) return s;
  if (absl::Status s = (*f)->Write(ids.data(), ids.size() * sizeof(uint64_t)); !s.ok()) return s;
  return (*f)->Commit();
}

}  // namespace

CommandRunner AddRenderCommand(CLI::App& app, CLI::App*& sub) {
  auto args = std::make_shared<RenderArgs>();
  sub = app.add_subcommand("render", kRenderHelp);
  AddXyzOption(*sub, "--eye", args->eye, "Camera position X,Y,Z (world)")->required();
  AddXyzOption(*sub, "--look-at", args->look_at, "Point the camera looks at X,Y,Z")->required();
  AddXyzOption(*sub, "--up", args->up, "Up direction X,Y,Z")->capture_default_str();
  sub->add_option("--camera", args->camera,
                  "pinhole; fisheye (equidistant, --fov across the width, up to 360; pixels "
                  "outside the image circle are black); ortho (parallel rays from a rectangle "
                  "--ortho-width wide around --eye: a nadir or pushbroom sensor)")
      ->check(CLI::IsMember({"pinhole", "fisheye", "ortho"}))
      ->capture_default_str();
  sub->add_option("--fov", args->fov, "Horizontal field of view, degrees")->capture_default_str();
  sub->add_option("--ortho-width", args->ortho_width, "Orthographic: image width, world units");
  sub->add_flag("--jitter", args->jitter, "A seeded random point of each pixel, not its centre");
  sub->add_option("--jitter-seed", args->jitter_seed, "Seed of --jitter")->capture_default_str();
  sub->add_flag("--via-rays", args->via_rays,
                "Send the frame's rays (f64) to IntersectStream instead of asking for the frame "
                "(TraceCamera): the same image, bit for bit, for comparison");
  sub->add_option("--rows-per-message", args->rows_per_message,
                  "TraceCamera: image rows per answer (0: the server's choice)");
  sub->add_option("--size", args->size, "Image size WxH")->capture_default_str();
  sub->add_option("--out", args->out, "Output PNG")->required();
  sub->add_option("--mode", args->mode,
                  "shade: Lambert by the geometric normal under --sun; depth: distance in grey "
                  "(the scale is printed); facet: a stable false colour per facet id; material: "
                  "each material's colour (the legend is printed), shaded as in shade mode")
      ->check(CLI::IsMember({"shade", "depth", "facet", "material"}))
      ->capture_default_str();
  AddXyzOption(*sub, "--sun", args->sun, "Direction towards the sun X,Y,Z (shade mode)")
      ->capture_default_str();
  sub->add_option("--ids", args->ids, "Also write every pixel's facet id to this file");
  return [args](Client& client, ProgressBar&) {
    absl::StatusOr<std::pair<uint32_t, uint32_t>> size = ParseSize(args->size);
    if (!size.ok()) return Fail(kExitBadInput, size.status());
    CameraSpec spec;
    spec.projection = args->camera == "fisheye" ? Projection::kFisheye
                      : args->camera == "ortho" ? Projection::kOrthographic
                                                : Projection::kPinhole;
    spec.eye = Vec3(args->eye);
    spec.look_at = Vec3(args->look_at);
    spec.up = Vec3(args->up);
    spec.fov_degrees = args->fov;
    spec.ortho_width = args->ortho_width;
    spec.width = size->first;
    spec.height = size->second;
    spec.jitter = args->jitter;
    spec.jitter_seed = args->jitter_seed;
    absl::StatusOr<Camera> camera = Camera::Make(spec);
    if (!camera.ok()) return Fail(kExitBadInput, camera.status());
    double sun[3] = {args->sun[0], args->sun[1], args->sun[2]};
    const double sun_len = std::sqrt(sun[0] * sun[0] + sun[1] * sun[1] + sun[2] * sun[2]);
    if (!(sun_len > 0) || !std::isfinite(sun_len)) {
      return Fail(kExitBadInput, absl::InvalidArgumentError("--sun must be a non-zero vector"));
    }
    for (double& c : sun) c /= sun_len;
    std::vector<std::array<uint8_t, 3>> palette;
    if (args->mode == "material") {
      absl::StatusOr<v1::SceneInfo> info = client.GetSceneInfo();
      if (!info.ok()) return Fail(kExitServerError, info.status());
      if (info->materials().empty()) {
        return Fail(kExitBadInput, absl::FailedPreconditionError(
                                       "--mode material: the server's scene has no materials "
                                       "(its mesh is version 1)"));
      }
      std::printf("materials:");
      for (int k = 0; k < info->materials_size(); ++k) {
        palette.push_back(MaterialColour(static_cast<uint32_t>(k), info->materials(k)));
        std::printf(" %d %s (%u,%u,%u)%s", k, info->materials(k).c_str(), palette.back()[0],
                    palette.back()[1], palette.back()[2],
                    k + 1 < info->materials_size() ? "," : "\n");
      }
    }

    const uint64_t pixels = camera->pixels();
    std::vector<uint8_t> rgb(3 * pixels);
    std::vector<uint64_t> ids(!args->ids.empty() ? pixels : 0);
    std::vector<float> depth(args->mode == "depth" ? pixels : 0);
    // Every pixel's hit: from the server's frame, or from the frame's rays sent as rays.
    std::vector<Hit> hits(pixels);
    absl::Status traced;
    if (args->via_rays) {
      std::vector<Ray> rays;
      std::vector<uint64_t> pixel_of;  // fisheye pixels outside the circle have no ray
      Ray r;
      for (uint64_t p = 0; p < pixels; ++p) {
        if (camera->PixelRay(p, r)) rays.push_back(r), pixel_of.push_back(p);
      }
      std::vector<Hit> got(rays.size());
      traced = client.IntersectInto(rays, got);
      for (size_t i = 0; i < got.size(); ++i) hits[pixel_of[i]] = got[i];
    } else {
      traced = client.TraceCamera(spec, hits, args->rows_per_message);
    }
    // The camera was checked above: a refusal now is the server's (exit 3, as for rejected rays).
    if (!traced.ok()) return Fail(kExitServerError, traced);
    for (uint64_t p = 0; p < pixels; ++p) {
      const Hit& h = hits[p];
      uint8_t* px = &rgb[3 * p];
      if (!ids.empty()) ids[p] = h.hit ? h.facet : kNoFacet;
      Ray r;
      if (!camera->PixelRay(p, r)) {  // outside a fisheye's image circle: black, no depth
        if (!depth.empty()) depth[p] = -1;
        continue;
      }
      if (!h.hit) {
        Sky(r, px);
        if (!depth.empty()) depth[p] = -1;
        continue;
      }
      if (args->mode == "facet") {
        FacetColour(h.facet, px);
      } else if (args->mode == "depth") {
        depth[p] = static_cast<float>(h.t);  // unit directions: t is in metres
      } else {
        // Two-sided Lambert: the normal turned towards the camera.
        double n[3] = {h.normal[0], h.normal[1], h.normal[2]};
        if (n[0] * r.dir[0] + n[1] * r.dir[1] + n[2] * r.dir[2] > 0) {
          for (double& c : n) c = -c;
        }
        const double lambert = std::max(0.0, n[0] * sun[0] + n[1] * sun[1] + n[2] * sun[2]);
        const double shade = kAmbient + (1 - kAmbient) * lambert;
        std::array<uint8_t, 3> base = {225, 215, 185};
        if (!palette.empty()) {
          if (h.material >= palette.size()) {
            return Fail(kExitServerError, absl::InternalError(absl::StrCat(
                                              "pixel ", p, ": material ", h.material,
                                              " is not one of the scene's ", palette.size())));
          }
          base = palette[h.material];
        }
        for (int c = 0; c < 3; ++c) px[c] = static_cast<uint8_t>(std::lround(base[c] * shade));
      }
    }
    if (!depth.empty()) {
      float near = std::numeric_limits<float>::infinity(), far = 0;
      for (float d : depth) {
        if (d >= 0) near = std::min(near, d), far = std::max(far, d);
      }
      const double span = far > near ? far - near : 1;
      for (uint64_t p = 0; p < pixels; ++p) {
        if (depth[p] < 0) continue;
        const auto g = static_cast<uint8_t>(std::lround(255 * (1 - (depth[p] - near) / span)));
        rgb[3 * p] = rgb[3 * p + 1] = rgb[3 * p + 2] = g;
      }
      if (far > 0) {
        std::printf("depth scale: white = %.3f m (nearest hit), black = %.3f m (farthest hit); "
                    "sky is blue\n", double{near}, double{far});
      } else {
        std::printf("depth scale: no pixel hit the scene\n");
      }
    }
    if (absl::Status s = WritePngRgb(args->out, size->first, size->second, rgb); !s.ok()) {
      return Fail(kExitWriteFailed, s);
    }
    if (!args->ids.empty()) {
      if (absl::Status s = WriteIds(args->ids, size->first, size->second, ids); !s.ok()) {
        return Fail(kExitWriteFailed, s);
      }
    }
    return kExitOk;
  };
}

}  // namespace mortar::client
