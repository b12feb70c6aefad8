// Fast Directional Chamfer Matching against brute-force chamfer matching on the same translation search (issue:
// "FDCM against brute-force chamfer matching on the same search in the same run: the same optimum, >= 20x
// faster"). The scene: an 800 x 600 working image (the localizer's working size) of a campus-like edge map —
// rectangular roof outlines at several orientations plus clutter — and a template of 60 wall tops placed at a
// known offset. Before the timings, both searches are run once and their optima printed: they must agree.
//   build/benchmarks/overhead_bench [--benchmark_filter=...]
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "localization/overhead/fdcm.h"

namespace {

using geoloc::ChamferCost;
using geoloc::DirectionalChamferMap;
using geoloc::Segment2d;

constexpr double kPi = 3.14159265358979323846;

struct Problem {
  std::vector<Segment2d> edges, tmpl;
  Eigen::Vector2d truth{23, -17};
};

const Problem& GetProblem() {
  static const Problem p = [] {
    Problem q;
    std::mt19937 rng(42);
    std::uniform_real_distribution<double> x(80, 720), y(80, 520), size(30, 110), ang(0, kPi / 2), u(0, 1);
    while (q.tmpl.size() < 60) {
      const Eigen::Vector2d o(x(rng), y(rng));
      const double w = size(rng), h = size(rng), a = ang(rng);
      const Eigen::Vector2d ex(std::cos(a), std::sin(a)), ey(-std::sin(a), std::cos(a));
      const Eigen::Vector2d c[4] = {o, o + w * ex, o + w * ex + h * ey, o + h * ey};
      for (int i = 0; i < 4; ++i) q.tmpl.push_back({c[i], c[(i + 1) % 4]});
    }
    for (const Segment2d& s : q.tmpl) {
      if (u(rng) < 0.85) q.edges.push_back({s.a + q.truth, s.b + q.truth});  // 15 % of the walls not seen
    }
    std::uniform_real_distribution<double> cx(0, 800), cy(0, 600), len(5, 40), any(0, kPi);
    for (int i = 0; i < 600; ++i) {
      const Eigen::Vector2d a(cx(rng), cy(rng));
      const double t = any(rng);
      q.edges.push_back({a, a + len(rng) * Eigen::Vector2d(std::cos(t), std::sin(t))});
    }
    return q;
  }();
  return p;
}

const DirectionalChamferMap& GetMap() {
  static const DirectionalChamferMap m(GetProblem().edges, 800, 600, geoloc::FdcmOptions());
  return m;
}

// The search: every integer translation in [-40, 40]^2 (6561 placements of the 60-segment template).
Eigen::Vector2d Search(bool brute, double* best_cost) {
  const Problem& p = GetProblem();
  const DirectionalChamferMap& m = GetMap();
  std::vector<int> channel;
  std::vector<DirectionalChamferMap::Piece> pieces;
  for (const Segment2d& s : p.tmpl) {
    channel.push_back(m.Channel(s.Angle()));
    m.AppendPieces(s.a, s.b, channel.back(), &pieces);
  }
  double best = 1e300;
  Eigen::Vector2d arg = Eigen::Vector2d::Zero();
  for (int dy = -40; dy <= 40; ++dy) {
    for (int dx = -40; dx <= 40; ++dx) {
      const Eigen::Vector2d t(dx, dy);
      ChamferCost c;
      if (brute) {
        for (size_t i = 0; i < p.tmpl.size(); ++i) m.AddSegmentCostBruteForce(p.tmpl[i].a + t, p.tmpl[i].b + t, channel[i], &c);
      } else {
        m.AddPiecesCost(pieces.data(), pieces.size(), t, &c);  // the template cut into pieces once, as the localizer does
      }
      const double v = c.Mean(m.options().truncation_px);
      if (v < best) best = v, arg = t;
    }
  }
  *best_cost = best;
  return arg;
}

void BM_FdcmSearch(benchmark::State& state) {
  GetMap();
  double cost = 0;
  for (auto _ : state) benchmark::DoNotOptimize(Search(false, &cost));
  state.counters["placements"] = 81 * 81;
}
BENCHMARK(BM_FdcmSearch)->Unit(benchmark::kMillisecond);

void BM_BruteForceChamferSearch(benchmark::State& state) {
  GetMap();
  double cost = 0;
  for (auto _ : state) benchmark::DoNotOptimize(Search(true, &cost));
  state.counters["placements"] = 81 * 81;
}
BENCHMARK(BM_BruteForceChamferSearch)->Unit(benchmark::kMillisecond);

void BM_BuildChamferMap(benchmark::State& state) {
  for (auto _ : state) {
    DirectionalChamferMap m(GetProblem().edges, 800, 600, geoloc::FdcmOptions());
    benchmark::DoNotOptimize(m.MemoryBytes());
  }
}
BENCHMARK(BM_BuildChamferMap)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  double cf = 0, cb = 0;
  const Eigen::Vector2d f = Search(false, &cf), b = Search(true, &cb);
  std::printf("optimum: FDCM (%g, %g) mean %.3f px; brute force (%g, %g) mean %.3f px; truth (%g, %g); %s\n", f.x(), f.y(), cf, b.x(),
              b.y(), cb, GetProblem().truth.x(), GetProblem().truth.y(), f == b ? "the same optimum" : "DIFFERENT optima");
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return f == b ? 0 : 1;
}
