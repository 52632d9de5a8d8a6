#include "bench_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "handeye/io/atomic_file.h"

namespace handeye::app {
namespace {

constexpr int kWidth = 1800;
constexpr int kHeight = 1000;
constexpr int kCols = 4;
constexpr int kRows = 2;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kTextScale = 0.45;
const cv::Scalar kInk(40, 40, 40);
const cv::Scalar kGrid(225, 225, 225);

struct Series {
  std::string name;
  cv::Scalar color;
  bool dashed = false;
  std::vector<double> x, y;
};

// A log-log panel: data range rounded out to 1-2-5 ticks.
struct Panel {
  cv::Rect area;  // the plotting area, inside the margins
  double x_lo = 1, x_hi = 10, y_lo = 1, y_hi = 10;
  int X(double x) const {
    return area.x + static_cast<int>(std::lround((std::log10(x) - std::log10(x_lo)) /
                                                 (std::log10(x_hi) - std::log10(x_lo)) * area.width));
  }
  int Y(double y) const {
    return area.y + area.height -
           static_cast<int>(std::lround((std::log10(y) - std::log10(y_lo)) /
                                        (std::log10(y_hi) - std::log10(y_lo)) * area.height));
  }
};

bool Plottable(double v) { return std::isfinite(v) && v > 0.0; }

// Tick label: plain below 10^4, "2e5" style above.
std::string Label(double v) {
  char buf[32];
  if (v < 1e4) {
    std::snprintf(buf, sizeof(buf), "%g", v);
  } else {
    const int e = static_cast<int>(std::floor(std::log10(v) + 1e-9));
    std::snprintf(buf, sizeof(buf), "%ge%d", v / std::pow(10.0, e), e);
  }
  return buf;
}

void Text(cv::Mat* img, const std::string& text, cv::Point at, double scale = kTextScale,
          const cv::Scalar& color = kInk, int thickness = 1) {
  cv::putText(*img, text, at, kFont, scale, color, thickness, cv::LINE_AA);
}

cv::Size TextSize(const std::string& text, double scale = kTextScale, int thickness = 1) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, thickness, &baseline);
}

// Text rotated by 90 degrees (reading upwards), centred vertically on `centre_y`.
void VerticalText(cv::Mat* img, const std::string& text, int left, int centre_y) {
  const cv::Size size = TextSize(text);
  cv::Mat strip(size.height + 8, size.width + 4, img->type(), cv::Scalar::all(255));
  Text(&strip, text, cv::Point(2, size.height + 2));
  cv::Mat rotated;
  cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int top = std::clamp(centre_y - rotated.rows / 2, 0, img->rows - rotated.rows);
  rotated.copyTo((*img)(cv::Rect(left, top, rotated.cols, rotated.rows)));
}

// Ticks of a log axis from lo to hi: 1-2-5 per decade for short ranges, decades otherwise.
std::vector<double> LogTicks(double lo, double hi) {
  std::vector<double> ticks;
  const bool fine = std::log10(hi / lo) <= 2.5;
  for (int e = static_cast<int>(std::floor(std::log10(lo))); e <= std::ceil(std::log10(hi)); ++e) {
    for (const double m : fine ? std::vector<double>{1, 2, 5} : std::vector<double>{1}) {
      const double v = m * std::pow(10.0, e);
      if (v >= lo * 0.999 && v <= hi * 1.001) ticks.push_back(v);
    }
  }
  return ticks;
}

void RoundOut(double* lo, double* hi) {
  if (!(*lo > 0.0) || !std::isfinite(*lo) || !std::isfinite(*hi)) {
    *lo = 1.0;
    *hi = 10.0;
    return;
  }
  const double steps[] = {1, 2, 5, 10};
  const double dlo = std::pow(10.0, std::floor(std::log10(*lo)));
  double new_lo = dlo;
  for (const double s : steps) {
    if (s * dlo <= *lo) new_lo = s * dlo;
  }
  const double dhi = std::pow(10.0, std::floor(std::log10(*hi)));
  double new_hi = 10 * dhi;
  for (int k = 3; k >= 0; --k) {
    if (steps[k] * dhi >= *hi) new_hi = steps[k] * dhi;
  }
  *lo = new_lo;
  *hi = new_hi > new_lo ? new_hi : 10 * new_lo;
}

void DrawDashed(cv::Mat* img, cv::Point a, cv::Point b, const cv::Scalar& color, int thickness) {
  const double length = std::hypot(b.x - a.x, b.y - a.y);
  const int dashes = std::max(1, static_cast<int>(length / 8.0));
  for (int k = 0; k < dashes; k += 2) {
    const double t0 = static_cast<double>(k) / dashes;
    const double t1 = std::min(1.0, static_cast<double>(k + 1) / dashes);
    cv::line(*img, a + (b - a) * t0, a + (b - a) * t1, color, thickness, cv::LINE_AA);
  }
}

// Draws axes, grid, ticks, labels and the series of one panel; x ticks at `x_ticks`.
void DrawPanel(cv::Mat* img, cv::Rect cell, const std::string& title, const std::string& x_label,
               const std::string& y_label, const std::vector<double>& x_ticks,
               const std::vector<Series>& series, bool legend) {
  Panel p;
  p.area = cv::Rect(cell.x + 70, cell.y + 35, cell.width - 95, cell.height - 90);
  double y_lo = std::numeric_limits<double>::infinity(), y_hi = 0.0;
  double x_lo = y_lo, x_hi = 0.0;
  for (const Series& s : series) {
    for (size_t k = 0; k < s.y.size(); ++k) {
      if (!Plottable(s.y[k]) || !Plottable(s.x[k])) continue;
      y_lo = std::min(y_lo, s.y[k]);
      y_hi = std::max(y_hi, s.y[k]);
      x_lo = std::min(x_lo, s.x[k]);
      x_hi = std::max(x_hi, s.x[k]);
    }
  }
  RoundOut(&y_lo, &y_hi);
  if (!(x_hi > x_lo)) {
    x_lo = 1;
    x_hi = 10;
  }
  // A little room left and right of the first and last parameter value.
  p.x_lo = x_lo / std::pow(x_hi / x_lo, 0.04);
  p.x_hi = x_hi * std::pow(x_hi / x_lo, 0.04);
  p.y_lo = y_lo;
  p.y_hi = y_hi;

  const cv::Size title_size = TextSize(title, 0.55, 1);
  Text(img, title, cv::Point(p.area.x + (p.area.width - title_size.width) / 2, cell.y + 22), 0.55);
  for (const double t : LogTicks(p.y_lo, p.y_hi)) {
    const int y = p.Y(t);
    cv::line(*img, cv::Point(p.area.x, y), cv::Point(p.area.x + p.area.width, y), kGrid, 1);
    const std::string label = Label(t);
    Text(img, label, cv::Point(p.area.x - 6 - TextSize(label).width, y + 5));
  }
  for (const double t : x_ticks) {
    const int x = p.X(t);
    cv::line(*img, cv::Point(x, p.area.y), cv::Point(x, p.area.y + p.area.height), kGrid, 1);
    const std::string label = Label(t);
    Text(img, label, cv::Point(x - TextSize(label).width / 2, p.area.y + p.area.height + 18));
  }
  cv::rectangle(*img, p.area, kInk, 1);
  const cv::Size x_size = TextSize(x_label);
  Text(img, x_label,
       cv::Point(p.area.x + (p.area.width - x_size.width) / 2, p.area.y + p.area.height + 40));
  VerticalText(img, y_label, cell.x + 4, p.area.y + p.area.height / 2);

  for (const Series& s : series) {
    cv::Point last(-1, -1);
    for (size_t k = 0; k < s.y.size(); ++k) {
      if (!Plottable(s.y[k]) || !Plottable(s.x[k])) {
        last = cv::Point(-1, -1);
        continue;
      }
      const cv::Point q(p.X(s.x[k]), p.Y(s.y[k]));
      if (last.x >= 0) {
        if (s.dashed) {
          DrawDashed(img, last, q, s.color, 2);
        } else {
          cv::line(*img, last, q, s.color, 2, cv::LINE_AA);
        }
      }
      cv::circle(*img, q, 4, s.color, cv::FILLED, cv::LINE_AA);
      last = q;
    }
  }
  if (!legend) return;
  int y = p.area.y + 16;
  for (const Series& s : series) {
    const cv::Point a(p.area.x + 10, y - 4), b(p.area.x + 40, y - 4);
    if (s.dashed) {
      DrawDashed(img, a, b, s.color, 2);
    } else {
      cv::line(*img, a, b, s.color, 2, cv::LINE_AA);
    }
    cv::circle(*img, (a + b) / 2, 4, s.color, cv::FILLED, cv::LINE_AA);
    Text(img, s.name, cv::Point(p.area.x + 48, y));
    y += 20;
  }
}

// Error series of one sweep: ours, the best OpenCV method of each version (per scenario), ViSP.
std::vector<Series> ErrorSeries(const std::vector<ScenarioSummary>& summaries,
                                const BenchSweep& sweep, bool rotation) {
  std::vector<Series> series = {
      {"two-step (ours)", cv::Scalar(200, 120, 0), false, {}, {}},
      {"joint (ours)", cv::Scalar(0, 160, 0), false, {}, {}},
      {"refined (ours)", cv::Scalar(0, 0, 220), false, {}, {}},
      {"best OpenCV 4.6 method", cv::Scalar(120, 120, 120), true, {}, {}},
      {"best PyPI OpenCV method", cv::Scalar(0, 140, 240), true, {}, {}},
      {"ViSP", cv::Scalar(160, 0, 160), true, {}, {}},
  };
  for (size_t k = 0; k < sweep.scenarios.size(); ++k) {
    const ScenarioSummary& s = summaries[static_cast<size_t>(sweep.scenarios[k])];
    const auto& stats = rotation ? s.rot : s.trans;
    auto best_of = [&](int first) {
      double best = std::numeric_limits<double>::quiet_NaN();
      for (int m = first; m < first + 5; ++m) {
        const double v = stats[static_cast<size_t>(m)].median;
        if (!std::isnan(v) && !(v >= best)) best = v;
      }
      return best;
    };
    const double values[] = {stats[kOursTwoStep].median, stats[kOursJoint].median,
                             stats[kOursRefined].median,  best_of(kCv46First),
                             best_of(kPypiFirst),         stats[kVisp].median};
    for (size_t j = 0; j < series.size(); ++j) {
      series[j].x.push_back(sweep.values[k]);
      series[j].y.push_back(values[j]);
    }
  }
  return series;
}

}  // namespace

void WriteBenchPlot(const BenchRun& run, const std::string& path) {
  cv::Mat img(kHeight, kWidth, CV_8UC3, cv::Scalar::all(255));
  std::vector<ScenarioSummary> summaries;
  for (const ScenarioResult& r : run.scenarios) summaries.push_back(Summarise(r));
  const int cell_w = kWidth / kCols;
  const int cell_h = (kHeight - 30) / kRows;
  auto cell = [&](int row, int col) { return cv::Rect(col * cell_w, 30 + row * cell_h, cell_w, cell_h); };
  char header[160];
  std::snprintf(header, sizeof(header),
                "handeye-bench: median errors over %d trials per scenario (log-log), seed %llu",
                run.trials, static_cast<unsigned long long>(run.seed));
  Text(&img, header, cv::Point(12, 22), 0.6, kInk, 1);

  for (size_t k = 0; k < run.sweeps.size() && k < 3; ++k) {
    const BenchSweep& sweep = run.sweeps[k];
    const int col = static_cast<int>(k);
    DrawPanel(&img, cell(0, col), "rotation error vs " + sweep.name, sweep.parameter,
              "median rotation error (deg)", sweep.values, ErrorSeries(summaries, sweep, true),
              false);
    DrawPanel(&img, cell(1, col), "translation error vs " + sweep.name, sweep.parameter,
              "median translation error (mm)", sweep.values,
              ErrorSeries(summaries, sweep, false), col == 0);
  }

  if (!run.timing.empty()) {
    std::vector<Series> timing = {
        {"AddPair + Solve (ours, median)", cv::Scalar(200, 120, 0), false, {}, {}},
        {"AddPair + Solve (ours, p99)", cv::Scalar(200, 120, 0), true, {}, {}},
        {"AddPair + SolveWarm (ours, median)", cv::Scalar(0, 0, 220), false, {}, {}},
        {"OpenCV 4.6 Tsai batch", cv::Scalar(120, 120, 120), true, {}, {}},
        {"OpenCV 4.6 Park batch", cv::Scalar(160, 0, 160), true, {}, {}},
    };
    std::vector<double> ticks;
    for (const TimingRow& t : run.timing) {
      ticks.push_back(t.stations);
      const double values[] = {t.full_median_us, t.full_p99_us, t.warm_median_us, t.tsai_median_us,
                               t.park_median_us};
      for (size_t j = 0; j < timing.size(); ++j) {
        timing[j].x.push_back(t.stations);
        timing[j].y.push_back(values[j]);
      }
    }
    DrawPanel(&img, cell(0, 3), "time per new station", "stations N", "time (us)", ticks, timing,
              true);
  }

  // The last cell explains the series of the error panels.
  const cv::Rect notes = cell(1, 3);
  int y = notes.y + 50;
  for (const std::string& line :
       {std::string("Error panels: median over trials per scenario."),
        std::string("Best OpenCV method: the smallest median of the"),
        std::string("five calibrateHandEye methods, per scenario."),
        std::string("Spread s: gripper angle U(s/9, s) deg (protocol: 45)."),
        std::string("Stations n: all n(n-1)/2 pairs (protocol: 10)."),
        std::string("Noise: all four sigmas multiplied (protocol: 1)."),
        std::string("Timing: one new consecutive pair per update;"),
        std::string("batch = calibrateHandEye on all N stations.")}) {
    Text(&img, line, cv::Point(notes.x + 20, y));
    y += 24;
  }

  std::vector<unsigned char> png;
  if (!cv::imencode(".png", img, png)) {
    throw std::runtime_error("cannot encode the plot as PNG");
  }
  io::WriteFileAtomically(path, std::string(png.begin(), png.end()));
}

}  // namespace handeye::app
