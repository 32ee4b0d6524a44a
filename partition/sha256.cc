#include "partition/sha256.h"

#include <openssl/evp.h>

#include "absl/strings/str_cat.h"
#include "common/check.h"

namespace mortar::partition {

struct Sha256::Context {
  EVP_MD_CTX* md = EVP_MD_CTX_new();
  ~Context() { EVP_MD_CTX_free(md); }
};

Sha256::Sha256() : ctx_(std::make_unique<Context>()) {
  MORTAR_CHECK(ctx_->md != nullptr && EVP_DigestInit_ex(ctx_->md, EVP_sha256(), nullptr) == 1);
}

Sha256::~Sha256() = default;

void Sha256::Update(const void* data, size_t bytes) {
  if (bytes > 0) EVP_DigestUpdate(ctx_->md, data, bytes);
}

std::string Sha256::Hex() {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx_->md, digest, &len);
  static const char* kHex = "0123456789abcdef";
  std::string out;
  out.reserve(2 * len);
  for (unsigned int i = 0; i < len; ++i) {
    out += kHex[digest[i] >> 4];
    out += kHex[digest[i] & 15];
  }
  return out;
}

std::string Sha256Hex(const std::vector<ConstBytes>& parts) {
  Sha256 digest;
  for (const ConstBytes& p : parts) digest.Update(p.data, p.bytes);
  return digest.Hex();
}

absl::Status Sha256Mismatch(const std::string& path, std::string_view got, std::string_view want) {
  if (got == want) return absl::OkStatus();
  return absl::DataLossError(absl::StrCat(path, ": damaged: SHA-256 ", std::string(got),
                                          ", the manifest says ", std::string(want)));
}

}  // namespace mortar::partition
