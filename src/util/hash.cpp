// SHA-256 via OpenSSL (its SHA extensions: 1.8 GB/s here, where libsodium's portable code
// made reading a frame's tiles from the pool take seconds); tokens and constant-time comparison
// via libsodium.
#include "util/hash.h"

#include <openssl/evp.h>
#include <openssl/sha.h>
#include <sodium.h>

#include <cstdio>
#include <memory>
#include <mutex>

namespace yafrid {

namespace {
void ensure_sodium() {
    static std::once_flag once;
    std::call_once(once, [] {
        if (sodium_init() < 0) std::abort();  // libsodium cannot work without its RNG
    });
}

std::string to_hex(const unsigned char* bytes, size_t n) {
    std::string out(n * 2, '0');
    static const char* digits = "0123456789abcdef";
    for (size_t i = 0; i < n; ++i) {
        out[2 * i] = digits[bytes[i] >> 4];
        out[2 * i + 1] = digits[bytes[i] & 15];
    }
    return out;
}
}  // namespace

std::string sha256_hex(const void* data, size_t size) {
    unsigned char out[SHA256_DIGEST_LENGTH];
    unsigned int n = 0;
    if (EVP_Digest(data, size, out, &n, EVP_sha256(), nullptr) != 1) std::abort();
    return to_hex(out, n);
}

std::string sha256_file_hex(const std::string& path) {
    std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "rb"), &std::fclose);
    if (!f) return "";
    std::unique_ptr<EVP_MD_CTX, void (*)(EVP_MD_CTX*)> ctx(EVP_MD_CTX_new(), &EVP_MD_CTX_free);
    if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1) return "";
    unsigned char buf[1 << 16];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f.get())) > 0)
        if (EVP_DigestUpdate(ctx.get(), buf, n) != 1) return "";
    if (std::ferror(f.get())) return "";
    unsigned char out[SHA256_DIGEST_LENGTH];
    unsigned int size = 0;
    if (EVP_DigestFinal_ex(ctx.get(), out, &size) != 1) return "";
    return to_hex(out, size);
}

bool is_sha256_hex(std::string_view s) {
    if (s.size() != 64) return false;
    for (char c : s)
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    return true;
}

std::string random_token(size_t bytes) {
    ensure_sodium();
    std::string raw(bytes, '\0');
    randombytes_buf(raw.data(), bytes);
    return to_hex(reinterpret_cast<const unsigned char*>(raw.data()), bytes);
}

bool secure_equal(std::string_view a, std::string_view b) {
    if (a.size() != b.size()) return false;
    ensure_sodium();
    return sodium_memcmp(a.data(), b.data(), a.size()) == 0;
}

std::string password_hash(std::string_view password) {
    ensure_sodium();
    char out[crypto_pwhash_STRBYTES];
    if (crypto_pwhash_str_alg(
            out, password.data(), password.size(), crypto_pwhash_OPSLIMIT_INTERACTIVE,
            crypto_pwhash_MEMLIMIT_INTERACTIVE, crypto_pwhash_ALG_ARGON2ID13) != 0)
        return {};
    return out;
}

bool password_verify(std::string_view hash, std::string_view password) {
    ensure_sodium();
    if (hash.empty() || hash.size() >= crypto_pwhash_STRBYTES) return false;
    std::string h(hash);  // NUL-terminated
    return crypto_pwhash_str_verify(h.c_str(), password.data(), password.size()) == 0;
}

}  // namespace yafrid
