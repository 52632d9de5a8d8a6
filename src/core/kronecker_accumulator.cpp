#include "handeye/core/kronecker_accumulator.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "handeye/core/lie.h"

namespace handeye::core {

Vector9d VecC(const Eigen::Matrix3d& M) { return Eigen::Map<const Vector9d>(M.data()); }

Eigen::Matrix3d UnvecC(const Vector9d& v) { return Eigen::Map<const Eigen::Matrix3d>(v.data()); }

Matrix9d RotationRows(const Eigen::Matrix3d& R_A, const Eigen::Matrix3d& R_B) {
  // vec_c(R_A R_X R_B^T) = (R_B (x) R_A) vec_c(R_X); block (a, b) of the Kronecker product
  // is R_B(a, b) R_A.
  Matrix9d M;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      M.block<3, 3>(3 * a, 3 * b) = -R_B(a, b) * R_A;
    }
  }
  M.diagonal().array() += 1.0;
  return M;
}

namespace {

using Matrix3x13d = Eigen::Matrix<double, 3, 13>;

// Rows [t^T (x) I3, I3 - R, -s] for the translation equation R_unknown t + (I - R) t_unknown = s.
Matrix3x13d TranslationRows(const Eigen::Vector3d& t, const Eigen::Matrix3d& R,
                            const Eigen::Vector3d& s) {
  Matrix3x13d K;
  for (int b = 0; b < 3; ++b) K.block<3, 3>(0, 3 * b) = t(b) * Eigen::Matrix3d::Identity();
  K.block<3, 3>(0, 9) = Eigen::Matrix3d::Identity() - R;
  K.col(12) = -s;
  return K;
}

constexpr char kMagic[4] = {'H', 'E', 'K', 'A'};
constexpr uint32_t kVersion = 1;

uint64_t Fnv1a(const char* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

class Writer {
 public:
  template <typename T>
  void Put(const T& v) {
    const char* p = reinterpret_cast<const char*>(&v);
    out_.append(p, sizeof(T));
  }
  template <typename Derived>
  void PutMatrix(const Eigen::MatrixBase<Derived>& m) {
    for (Eigen::Index i = 0; i < m.size(); ++i) Put<double>(m.derived().data()[i]);
  }
  std::string& str() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  Reader(const std::string& in, size_t end) : in_(in), end_(end) {}
  template <typename T>
  bool Get(T* v) {
    if (pos_ + sizeof(T) > end_) return false;
    std::memcpy(v, in_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  template <typename Derived>
  bool GetMatrix(Eigen::MatrixBase<Derived>* m) {
    for (Eigen::Index i = 0; i < m->size(); ++i) {
      if (!Get<double>(&m->derived().data()[i])) return false;
    }
    return true;
  }
  bool AtEnd() const { return pos_ == end_; }

 private:
  const std::string& in_;
  size_t end_;
  size_t pos_ = 0;
};

}  // namespace

void KroneckerAccumulator::Options::Validate() const {
  if (!(forgetting > 0.0 && forgetting <= 1.0)) {
    throw std::invalid_argument("forgetting must be in (0, 1], got " + std::to_string(forgetting));
  }
  if (max_segments < 1 || max_segments > kMaxSegments) {
    throw std::invalid_argument("max_segments must be in [1, " + std::to_string(kMaxSegments) +
                                "], got " + std::to_string(max_segments));
  }
}

KroneckerAccumulator::KroneckerAccumulator() : KroneckerAccumulator(Options()) {}

KroneckerAccumulator::KroneckerAccumulator(Options options) : options_(options) {
  options_.Validate();
  segments_.reserve(static_cast<size_t>(options_.max_segments));
}

double KroneckerAccumulator::DecayTo(int64_t from_epoch) const {
  if (options_.forgetting == 1.0) return 1.0;
  return std::pow(options_.forgetting, static_cast<double>(pair_count_ - from_epoch));
}

bool KroneckerAccumulator::Add(const MotionPair& pair) {
  if (!pair.A.matrix().allFinite() || !pair.B.matrix().allFinite()) return false;
  auto it = std::lower_bound(segments_.begin(), segments_.end(), pair.segment,
                             [](const Segment& s, int id) { return s.id < id; });
  if (it == segments_.end() || it->id != pair.segment) {
    if (static_cast<int>(segments_.size()) >= options_.max_segments) return false;
    Segment fresh;
    fresh.id = pair.segment;
    fresh.epoch = pair_count_;
    it = segments_.insert(it, fresh);
  }

  const Eigen::Matrix3d R_A = pair.A.linear();
  const Eigen::Matrix3d R_B = pair.B.linear();
  const Eigen::Vector3d t_A = pair.A.translation();
  const Eigen::Vector3d t_B = pair.B.translation();

  // Advance the epoch by one pair: older contributions decay by gamma.
  const double gamma = options_.forgetting;
  ++pair_count_;
  const double decay = DecayTo(it->epoch);
  rotation_ *= gamma;
  axis_correlation_ *= gamma;
  weight_ = gamma * weight_ + 1.0;
  if (decay != 1.0) {
    it->N_X *= decay;
    it->N_Y *= decay;
    it->weight *= decay;
  }
  it->epoch = pair_count_;

  // M = I - K with K = R_B (x) R_A orthogonal (a Kronecker product of rotations), so
  // M^T M = 2 I - K - K^T: 81 additions instead of a 9x9x9 product.
  const Matrix9d K = Matrix9d::Identity() - RotationRows(R_A, R_B);
  rotation_ -= K + K.transpose();
  rotation_.diagonal().array() += 2.0;
  axis_correlation_.noalias() += LogSO3(R_A) * LogSO3(R_B).transpose();
  const Matrix3x13d K_X = TranslationRows(t_B, R_A, t_A);
  const Matrix3x13d K_Y = TranslationRows(t_A, R_B, t_B);
  it->N_X.noalias() += K_X.transpose() * K_X;
  it->N_Y.noalias() += K_Y.transpose() * K_Y;
  it->weight += 1.0;
  return true;
}

void KroneckerAccumulator::Reset() { *this = KroneckerAccumulator(options_); }

SegmentBlocks KroneckerAccumulator::SegmentAt(int k) const {
  const Segment& s = segments_[static_cast<size_t>(k)];
  const double decay = DecayTo(s.epoch);
  SegmentBlocks b;
  b.segment = s.id;
  b.weight = decay * s.weight;
  b.N_X = decay * s.N_X;
  b.N_Y = decay * s.N_Y;
  return b;
}

std::vector<SegmentBlocks> KroneckerAccumulator::Segments() const {
  std::vector<SegmentBlocks> out;
  out.reserve(segments_.size());
  for (int k = 0; k < SegmentCount(); ++k) out.push_back(SegmentAt(k));
  return out;
}

SegmentBlocks KroneckerAccumulator::Total() const {
  SegmentBlocks total;
  for (const Segment& s : segments_) {
    const double decay = DecayTo(s.epoch);
    total.weight += decay * s.weight;
    total.N_X += decay * s.N_X;
    total.N_Y += decay * s.N_Y;
  }
  return total;
}

std::string KroneckerAccumulator::Serialize() const {
  Writer w;
  w.str().append(kMagic, 4);
  w.Put<uint32_t>(kVersion);
  w.Put<double>(options_.forgetting);
  w.Put<int32_t>(options_.max_segments);
  w.Put<double>(weight_);
  w.Put<int64_t>(pair_count_);
  w.PutMatrix(rotation_);
  w.PutMatrix(axis_correlation_);
  w.Put<uint32_t>(static_cast<uint32_t>(segments_.size()));
  for (const Segment& s : segments_) {
    w.Put<int32_t>(s.id);
    w.Put<int64_t>(s.epoch);
    w.Put<double>(s.weight);
    w.PutMatrix(s.N_X);
    w.PutMatrix(s.N_Y);
  }
  const uint64_t checksum = Fnv1a(w.str().data(), w.str().size());
  w.Put<uint64_t>(checksum);
  return w.str();
}

bool KroneckerAccumulator::Deserialize(const std::string& bytes, std::string* error) {
  auto fail = [error](const std::string& why) {
    if (error != nullptr) *error = "accumulator state: " + why;
    return false;
  };
  if (bytes.size() < 4 + sizeof(uint32_t) + sizeof(uint64_t)) {
    return fail("truncated (" + std::to_string(bytes.size()) + " bytes)");
  }
  if (std::memcmp(bytes.data(), kMagic, 4) != 0) return fail("bad magic, not an accumulator");
  const size_t body = bytes.size() - sizeof(uint64_t);
  uint64_t stored = 0;
  std::memcpy(&stored, bytes.data() + body, sizeof(uint64_t));
  if (stored != Fnv1a(bytes.data(), body)) return fail("checksum mismatch (corrupted)");

  Reader r(bytes, body);
  char magic[4];
  for (char& c : magic) r.Get(&c);
  uint32_t version = 0;
  r.Get(&version);
  if (version != kVersion) return fail("unsupported version " + std::to_string(version));

  KroneckerAccumulator restored;
  int32_t max_segments = 0;
  uint32_t n_segments = 0;
  if (!r.Get(&restored.options_.forgetting) || !r.Get(&max_segments) ||
      !r.Get(&restored.weight_) || !r.Get(&restored.pair_count_) ||
      !r.GetMatrix(&restored.rotation_) || !r.GetMatrix(&restored.axis_correlation_) ||
      !r.Get(&n_segments)) {
    return fail("truncated header");
  }
  restored.options_.max_segments = max_segments;
  try {
    restored.options_.Validate();
  } catch (const std::invalid_argument& e) {
    return fail(std::string("bad options: ") + e.what());
  }
  if (n_segments > static_cast<uint32_t>(max_segments)) {
    return fail("segment count " + std::to_string(n_segments) + " exceeds max_segments");
  }
  restored.segments_.resize(n_segments);
  for (Segment& s : restored.segments_) {
    if (!r.Get(&s.id) || !r.Get(&s.epoch) || !r.Get(&s.weight) || !r.GetMatrix(&s.N_X) ||
        !r.GetMatrix(&s.N_Y)) {
      return fail("truncated segment");
    }
    if (!s.N_X.allFinite() || !s.N_Y.allFinite() || !std::isfinite(s.weight)) {
      return fail("non-finite value in segment " + std::to_string(s.id));
    }
    if (s.epoch < 0 || s.epoch > restored.pair_count_ || s.weight < 0.0) {
      return fail("segment " + std::to_string(s.id) + " has epoch " + std::to_string(s.epoch) +
                  " and weight " + std::to_string(s.weight) + " (pair count " +
                  std::to_string(restored.pair_count_) + ")");
    }
    if (&s != &restored.segments_.front() && (&s - 1)->id >= s.id) {
      return fail("segment ids not strictly increasing at " + std::to_string(s.id));
    }
  }
  if (restored.pair_count_ < 0 || restored.weight_ < 0.0) {
    return fail("negative pair count or weight");
  }
  if (!r.AtEnd()) return fail("trailing bytes");
  if (!restored.rotation_.allFinite() || !restored.axis_correlation_.allFinite() ||
      !std::isfinite(restored.weight_)) {
    return fail("non-finite value in rotation block");
  }
  *this = std::move(restored);
  return true;
}

}  // namespace handeye::core
