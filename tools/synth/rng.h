#pragma once
// A deterministic random number generator whose output is the same on every platform and standard library
// (std::normal_distribution is not): mt19937_64 for the bits, our own uniform and Box-Muller normal on top.
#include <cmath>
#include <cstdint>
#include <random>
#include <string>

namespace geoloc::synth {

class Rng {
 public:
  // `stream` separates independent streams of one seed ("scanner", "drone"), so that changing one part of a
  // scene does not change the random numbers of another.
  Rng(std::uint64_t seed, const std::string& stream) : engine_(Mix(seed, stream)) {}

  double Uniform() { return static_cast<double>(engine_() >> 11) * (1.0 / 9007199254740992.0); }  // [0, 1)
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  int UniformInt(int lo, int hi) {  // [lo, hi]
    return lo + static_cast<int>(engine_() % static_cast<std::uint64_t>(hi - lo + 1));
  }
  bool Bernoulli(double p) { return Uniform() < p; }
  double Normal(double mean = 0.0, double sigma = 1.0) {
    if (has_spare_) {
      has_spare_ = false;
      return mean + sigma * spare_;
    }
    double u1 = Uniform();
    while (u1 <= 1e-300) u1 = Uniform();
    const double u2 = Uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * 3.14159265358979323846 * u2);
    has_spare_ = true;
    return mean + sigma * r * std::cos(2.0 * 3.14159265358979323846 * u2);
  }

  // FNV-1a of the stream name mixed with the seed (splitmix64 finalizer).
  static std::uint64_t Mix(std::uint64_t seed, const std::string& stream) {
    std::uint64_t h = 1469598103934665603ull;
    for (unsigned char c : stream) h = (h ^ c) * 1099511628211ull;
    std::uint64_t z = seed ^ h;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }

 private:
  std::mt19937_64 engine_;
  bool has_spare_ = false;
  double spare_ = 0;
};

// A stateless hash of integer coordinates to [0, 1), for procedural textures that do not depend on the order
// in which pixels are rendered.
inline double Hash01(std::int64_t a, std::int64_t b, std::int64_t c, std::uint64_t seed) {
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ull * static_cast<std::uint64_t>(a) +
                    0xc2b2ae3d27d4eb4full * static_cast<std::uint64_t>(b) +
                    0x165667b19e3779f9ull * static_cast<std::uint64_t>(c);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * (1.0 / 9007199254740992.0);
}

}  // namespace geoloc::synth
