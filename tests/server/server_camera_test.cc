// TraceCamera (FORMATS.md §5, common/camera.h) on a live server at UTM coordinates: every
// projection's frame equals, bit for bit, the same frame's rays sent in f64; hit_fields; bands of
// any height; bad cameras refused naming the field; and mortar-query render with and without
// --via-rays writing the same files. A DRIVER test run at MORTAR_TEST_NP = 1, 2, 3.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <bit>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "client/client.h"
#include "common/camera.h"
#include "tests/common/test_support.h"
#include "tests/raycast/chunked_test_util.h"
#include "tests/server/server_process.h"
#include "tests/server/shared_server.h"

namespace mortar::testing {
namespace {

constexpr uint64_t kMaxBatchRays = 5000;

SharedServerEnvironment* const kEnv = AddSharedServer(
    new SharedServerEnvironment({{48, 1, 1, 1.0, {500000, 4500000, 100}, 5},
                                 1000,
                                 {"--max-batch-rays", std::to_string(kMaxBatchRays)}}));

class ServerCamera : public ::testing::Test {
 protected:
  void SetUp() override {
    if (kEnv->shared() == nullptr) GTEST_FAIL() << "the server did not start";
    const auto& b = kEnv->shared()->reference.bounds;
    centre_ = {0.5 * (b[0] + b[3]), 0.5 * (b[1] + b[4]), b[2]};
    span_ = b[3] - b[0];
    top_ = b[5];
  }
  ServerProcess& server() { return *kEnv->shared()->server; }

  // A view of the landscape from above and aside, in each projection.
  CameraSpec View(Projection projection) const {
    CameraSpec c;
    c.projection = projection;
    c.width = 64;
    c.height = 48;
    c.eye = {centre_[0] - 0.9 * span_, centre_[1] - 0.7 * span_, top_ + 0.8 * span_};
    c.look_at = centre_;
    c.fov_degrees = projection == Projection::kFisheye ? 200 : 50;
    if (projection != Projection::kPinhole) {  // nadir, north up
      c.eye = {centre_[0], centre_[1], top_ + (projection == Projection::kFisheye ? 5 : 50)};
      c.look_at = {centre_[0], centre_[1], top_ - 100};
      c.up = {0, 1, 0};
      c.ortho_width = 0.9 * span_;
    }
    return c;
  }

  // The frame's rays sent as rays: the hit of every pixel (a miss without a ray).
  std::vector<Hit> ViaRays(client::Client& client, const CameraSpec& spec) {
    const Camera camera = Camera::Make(spec).value();
    std::vector<Ray> rays;
    std::vector<uint64_t> pixel_of;
    Ray r;
    for (uint64_t p = 0; p < camera.pixels(); ++p) {
      if (camera.PixelRay(p, r)) rays.push_back(r), pixel_of.push_back(p);
    }
    std::vector<Hit> got(rays.size()), hits(camera.pixels());
    const absl::Status st = client.IntersectInto(rays, got);
    EXPECT_TRUE(st.ok()) << st;
    for (size_t i = 0; i < got.size(); ++i) hits[pixel_of[i]] = got[i];
    return hits;
  }

  grpc::Status Raw(const v1::CameraRequest& request, int* messages = nullptr) {
    auto stub = v1::RayService::NewStub(
        grpc::CreateChannel(server().address(), grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    auto reader = stub->TraceCamera(&context, request);
    v1::HitBatch band;
    int n = 0;
    while (reader->Read(&band)) ++n;
    if (messages) *messages = n;
    return reader->Finish();
  }

  static v1::CameraRequest GoodRequest() {
    v1::CameraRequest r;
    r.mutable_eye()->set_z(1000);
    r.mutable_look_at()->set_x(1);
    r.set_fov_degrees(60);
    r.set_width(100);
    r.set_height(10);
    return r;
  }

  std::array<double, 3> centre_{};
  double span_ = 0, top_ = 0;
};

TEST_F(ServerCamera, EveryProjectionEqualsItsRaysBitForBit) {
  auto client = server().Connect();
  for (Projection projection :
       {Projection::kPinhole, Projection::kFisheye, Projection::kOrthographic}) {
    for (bool jitter : {false, true}) {
      SCOPED_TRACE(absl::StrFormat("%s, jitter %d", ProjectionName(projection), jitter));
      CameraSpec spec = View(projection);
      spec.jitter = jitter;
      spec.jitter_seed = 12345;
      const std::vector<Hit> want = ViaRays(*client, spec);
      for (uint32_t rows : {0u, 7u, 48u}) {
        std::vector<Hit> got(want.size());
        ASSERT_TRUE(client->TraceCamera(spec, got, rows).ok());
        size_t hits = 0;
        for (size_t p = 0; p < want.size(); ++p) {
          ASSERT_TRUE(raycast::testing::SameBits(got[p], want[p]))
              << "pixel " << p << " rows " << rows;
          ASSERT_EQ(got[p].material, want[p].material) << "pixel " << p;
          hits += got[p].hit;
        }
        EXPECT_GT(hits, want.size() / 4) << "the view must show the landscape";
        if (projection != Projection::kOrthographic) {
          EXPECT_LT(hits, want.size());
        }
        if (projection != Projection::kFisheye) {
          EXPECT_EQ(client->last_stats().rays(), want.size());
        }
      }
    }
  }
}

TEST_F(ServerCamera, FisheyePixelsOutsideTheImageCircleAreMisses) {
  auto client = server().Connect();
  CameraSpec spec = View(Projection::kFisheye);
  spec.fov_degrees = 360;  // every direction, the image circle touching the sides
  std::vector<Hit> got(spec.width * spec.height);
  ASSERT_TRUE(client->TraceCamera(spec, got).ok());
  EXPECT_FALSE(got[0].hit);  // a corner
  EXPECT_FALSE(got[spec.width * spec.height - 1].hit);
  EXPECT_LT(client->last_stats().rays(), got.size());  // only the circle's pixels were traced
  EXPECT_GT(client->last_stats().rays(), got.size() / 2);
}

TEST_F(ServerCamera, HitFieldsTAndFacetOnlyThoseComeBack) {
  auto full = server().Connect();
  client::ClientOptions options;
  options.target = server().address();
  options.hit_fields = kHitT | kHitFacet;
  auto some = client::Client::Connect(options).value();
  const CameraSpec spec = View(Projection::kPinhole);
  std::vector<Hit> all(spec.width * spec.height), two(all.size());
  ASSERT_TRUE(full->TraceCamera(spec, all).ok());
  ASSERT_TRUE(some->TraceCamera(spec, two).ok());
  for (size_t p = 0; p < all.size(); ++p) {
    ASSERT_EQ(two[p].hit, all[p].hit) << p;
    ASSERT_EQ(two[p].facet, all[p].facet) << p;
    ASSERT_EQ(std::bit_cast<uint64_t>(two[p].t), std::bit_cast<uint64_t>(all[p].t)) << p;
    ASSERT_EQ(two[p].u, 0.0f);
    ASSERT_EQ(two[p].normal[2], 0.0f);
  }
}

TEST_F(ServerCamera, BadCamerasAreInvalidArgumentNamingTheField) {
  struct Case {
    const char* why;
    void (*spoil)(v1::CameraRequest&);
  };
  const Case cases[] = {
      {"width x height = 0x10 has no pixels", [](v1::CameraRequest& r) { r.set_width(0); }},
      {"fov_degrees = 180 is not in (0, 180) for a pinhole camera",
       [](v1::CameraRequest& r) { r.set_fov_degrees(180); }},
      {"fov_degrees = 0 is not in (0, 180)", [](v1::CameraRequest& r) { r.set_fov_degrees(0); }},
      {"fov_degrees = 361 is not in (0, 360] for a fisheye camera",
       [](v1::CameraRequest& r) {
         r.set_projection(v1::CameraRequest::FISHEYE);
         r.set_fov_degrees(361);
       }},
      {"up is zero",
       [](v1::CameraRequest& r) {
         r.mutable_up()->set_x(0);
         r.mutable_up()->set_z(0);
       }},
      {"up is parallel to the view direction",
       [](v1::CameraRequest& r) {
         r.mutable_up()->set_x(-1);
         r.mutable_up()->set_z(1000);
       }},
      {"eye is not set", [](v1::CameraRequest& r) { r.clear_eye(); }},
      {"look_at equals eye", [](v1::CameraRequest& r) { *r.mutable_look_at() = r.eye(); }},
      {"ortho_width = 0 is not a positive width",
       [](v1::CameraRequest& r) { r.set_projection(v1::CameraRequest::ORTHOGRAPHIC); }},
      {"eye has a coordinate that is not finite",
       [](v1::CameraRequest& r) { r.mutable_eye()->set_y(std::nan("")); }},
      {"rows_per_message = 60 rows of width 100 = 6000 pixels is over the server's "
       "--max-batch-rays of 5000 per message band",
       [](v1::CameraRequest& r) { r.set_rows_per_message(60); }},
      {"width = 6000 pixels is over the server's --max-batch-rays of 5000",
       [](v1::CameraRequest& r) { r.set_width(6000); }},
      {"hit_fields: 'normal' is not a HitBatch field",
       [](v1::CameraRequest& r) { r.mutable_hit_fields()->add_paths("normal"); }},
  };
  for (const Case& c : cases) {
    v1::CameraRequest request = GoodRequest();
    request.mutable_up()->set_z(1);
    c.spoil(request);
    const grpc::Status st = Raw(request);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.why;
    EXPECT_NE(st.error_message().find(c.why), std::string::npos)
        << "want '" << c.why << "', got '" << st.error_message() << "'";
  }
  // The server goes on: a good request, 10 rows of 100 in bands of at most 50 rows (5000 pixels).
  int messages = 0;
  const grpc::Status ok = Raw(GoodRequest(), &messages);
  EXPECT_TRUE(ok.ok()) << ok.error_message();
  EXPECT_EQ(messages, 1);
}

TEST_F(ServerCamera, ABatchOfFloatAndDoubleDirectionsIsRefused) {
  auto stub = v1::RayService::NewStub(
      grpc::CreateChannel(server().address(), grpc::InsecureChannelCredentials()));
  v1::RayBatch batch;
  for (double c : {centre_[0], centre_[1], top_ + 10}) batch.add_origins(c);
  for (float c : {0.f, 0.f, -1.f}) batch.add_directions(c);
  for (double c : {0.0, 0.0, -1.0}) batch.add_directions_f64(c);
  grpc::ClientContext context;
  v1::HitBatch answer;
  const grpc::Status st = stub->Intersect(&context, batch, &answer);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("both float (directions) and double (directions_f64)"),
            std::string::npos)
      << st.error_message();
  batch.clear_directions();
  grpc::ClientContext again;
  const grpc::Status good = stub->Intersect(&again, batch, &answer);
  ASSERT_TRUE(good.ok()) << good.error_message();
  EXPECT_EQ(answer.facet_size(), 1);
}

TEST_F(ServerCamera, MortarQueryRenderWritesTheSameFilesViaRays) {
  const TempDir dir;
  for (const char* camera : {"pinhole", "fisheye", "ortho"}) {
    SCOPED_TRACE(camera);
    const CameraSpec spec = View(std::string(camera) == "fisheye" ? Projection::kFisheye
                                 : std::string(camera) == "ortho" ? Projection::kOrthographic
                                                                  : Projection::kPinhole);
    auto xyz = [](const std::array<double, 3>& v) {
      return absl::StrFormat("%.17g,%.17g,%.17g", v[0], v[1], v[2]);
    };
    std::vector<std::string> files;
    for (bool via_rays : {false, true}) {
      const std::string png = dir.File(absl::StrCat(camera, via_rays, ".png"));
      const std::string ids = dir.File(absl::StrCat(camera, via_rays, ".ids"));
      std::vector<std::string> argv = {ToolPath("mortar-query"),
                                       "--server",
                                       server().address(),
                                       "render",
                                       "--camera",
                                       camera,
                                       "--eye",
                                       xyz(spec.eye),
                                       "--look-at",
                                       xyz(spec.look_at),
                                       "--up",
                                       xyz(spec.up),
                                       "--fov",
                                       absl::StrCat(spec.fov_degrees),
                                       "--size",
                                       "64x48",
                                       "--out",
                                       png,
                                       "--ids",
                                       ids,
                                       "--jitter",
                                       "--jitter-seed",
                                       "9"};
      if (spec.projection == Projection::kOrthographic) {
        argv.push_back("--ortho-width");
        argv.push_back(absl::StrFormat("%.17g", spec.ortho_width));
      }
      if (via_rays) argv.push_back("--via-rays");
      const CommandResult r = RunCommand(argv, 120);
      ASSERT_EQ(r.exit_code, 0) << r.output;
      files.push_back(ReadFileBytes(png) + ReadFileBytes(ids));
    }
    EXPECT_GT(files[0].size(), 24 + 8 * 64 * 48u);
    EXPECT_TRUE(files[0] == files[1]) << "TraceCamera and --via-rays wrote different files";
  }
}

}  // namespace
}  // namespace mortar::testing
