#include "handeye/core/kronecker_accumulator.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>


namespace handeye::core {

Vector9d VecC(const Eigen::Matrix3d& M) { return Eigen::Map<const Vector9d>(M.data()); }

Eigen::Matrix3d UnvecC(const Vector9d& v) { return Eigen::Map<const Eigen::Matrix3d>(v.data()); }

namespace {

using Matrix3x13d = Eigen::Matrix<double, 3, 13>;

// Products of these fixed-size blocks are written lazyProduct: beyond 20 in rows + columns +
// depth Eigen otherwise takes its blocked matrix-product path, whose set-up costs more than
// the product at this size.

// A (x) B for 3x3 factors: block (a, b) is A(a, b) B.
Matrix9d Kron(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  Matrix9d K;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) K.block<3, 3>(3 * a, 3 * b) = A(a, b) * B;
  }
  return K;
}

bool IsFinite(const Station& s) {
  return s.T_base_ee.matrix().allFinite() && s.T_cam_ref.matrix().allFinite();
}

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
constexpr uint32_t kVersion = 2;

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

Matrix9d RotationRows(const Eigen::Matrix3d& R_A, const Eigen::Matrix3d& R_B) {
  // vec_c(R_A R_X R_B^T) = (R_B (x) R_A) vec_c(R_X).
  return Matrix9d::Identity() - Kron(R_B, R_A);
}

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

std::vector<KroneckerAccumulator::Segment>::iterator KroneckerAccumulator::FindOrOpenSegment(
    int id) {
  auto it = std::lower_bound(segments_.begin(), segments_.end(), id,
                             [](const Segment& s, int key) { return s.id < key; });
  if (it != segments_.end() && it->id == id) return it;
  if (static_cast<int>(segments_.size()) >= options_.max_segments) return segments_.end();
  Segment fresh;
  fresh.id = id;
  fresh.epoch = pair_count_;
  return segments_.insert(it, fresh);
}

void KroneckerAccumulator::AdvanceClock(int64_t pairs, double weight, Segment* seg) {
  // Everything added earlier decays by gamma per pair; the new pairs do not decay each other.
  const double step = std::pow(options_.forgetting, static_cast<double>(pairs));
  pair_count_ += pairs;
  rotation_ *= step;
  weight_ = step * weight_ + weight;
  const double decay = DecayTo(seg->epoch);
  if (decay != 1.0) {
    seg->N_X *= decay;
    seg->N_Y *= decay;
    seg->weight *= decay;
  }
  seg->epoch = pair_count_;
  seg->weight += weight;
}

bool KroneckerAccumulator::Add(const MotionPair& pair) {
  if (!pair.A.matrix().allFinite() || !pair.B.matrix().allFinite()) return false;
  const auto it = FindOrOpenSegment(pair.segment);
  if (it == segments_.end()) return false;

  const Eigen::Matrix3d R_A = pair.A.linear();
  const Eigen::Matrix3d R_B = pair.B.linear();
  const Eigen::Vector3d t_A = pair.A.translation();
  const Eigen::Vector3d t_B = pair.B.translation();

  AdvanceClock(1, 1.0, &*it);
  // M = I - K with K = R_B (x) R_A orthogonal (a Kronecker product of rotations), so
  // M^T M = 2 I - K - K^T: 81 additions instead of a 9x9x9 product.
  const Matrix9d K = Kron(R_B, R_A);
  rotation_ -= K + K.transpose();
  rotation_.diagonal().array() += 2.0;
  const Matrix3x13d K_X = TranslationRows(t_B, R_A, t_A);
  const Matrix3x13d K_Y = TranslationRows(t_A, R_B, t_B);
  it->N_X.noalias() += K_X.transpose().lazyProduct(K_X);
  it->N_Y.noalias() += K_Y.transpose().lazyProduct(K_Y);
  return true;
}

void KroneckerAccumulator::TranslationSums::Add(const Eigen::Isometry3d& H,
                                                const Eigen::Isometry3d& C) {
  const Eigen::Matrix3d R_H = H.linear();
  const Eigen::Matrix3d R_C = C.linear();
  // a_i = [t_Ci^T (x) R_Hi, R_Hi, t_Hi], F_i = R_Ci^T (x) R_Hi.
  Matrix3x13d a_i;
  for (int c = 0; c < 3; ++c) a_i.block<3, 3>(0, 3 * c) = C.translation()(c) * R_H;
  a_i.block<3, 3>(0, 9) = R_H;
  a_i.col(12) = H.translation();
  const Matrix9d F_i = Kron(R_C.transpose(), R_H);
  aa.noalias() += a_i.transpose().lazyProduct(a_i);
  a += a_i;
  cc += Kron(R_C, R_C);
  for (int c = 0; c < 3; ++c) aef[c].noalias() += a_i.transpose().lazyProduct(F_i.middleRows<3>(3 * c));
  f += F_i;
}

Matrix13d KroneckerAccumulator::TranslationSums::PairBlock(const Eigen::Isometry3d& H_j,
                                                           const Eigen::Isometry3d& C_j,
                                                           double weight) const {
  // b_j = [0, -R_Hj, -t_Hj], G_j = -(u_j^T (x) I3), u_j = R_Cj^T t_Cj.
  const Eigen::Vector3d u = C_j.linear().transpose() * C_j.translation();
  Matrix3x13d b = Matrix3x13d::Zero();
  b.block<3, 3>(0, 9) = -H_j.linear();
  b.col(12) = -H_j.translation();
  Eigen::Matrix<double, 3, 9> G;
  for (int c = 0; c < 3; ++c) G.block<3, 3>(0, 3 * c) = -u(c) * Eigen::Matrix3d::Identity();

  // Q_j = (sum a_i)^T b_j + [-sum_c u_c (sum a_i^T E_c F_i) + b_j^T G_j (sum F_i), 0].
  Matrix13d Q = a.transpose().lazyProduct(b);
  const Eigen::Matrix<double, 3, 9> Gf = G.lazyProduct(f);
  Matrix13x9d QF = b.transpose().lazyProduct(Gf);
  for (int c = 0; c < 3; ++c) QF -= u(c) * aef[c];
  Q.leftCols<9>() += QF;

  // sum_i F_i^T G_j^T G_j F_i = V (x) I3, V = sum_i R_Ci u u^T R_Ci^T.
  const Eigen::Matrix3d V = UnvecC(cc * VecC(u * u.transpose()));
  Matrix13d N = aa + Q + Q.transpose();
  N.noalias() += weight * b.transpose().lazyProduct(b);
  N.topLeftCorner<9, 9>() += Kron(V, Eigen::Matrix3d::Identity());
  return N;
}

bool KroneckerAccumulator::AddStation(const Station& station, Setup setup) {
  if (!IsFinite(station)) return false;
  auto sums = std::lower_bound(stations_.begin(), stations_.end(), station.segment,
                               [](const StationSums& s, int key) { return s.id < key; });
  const bool known = sums != stations_.end() && sums->id == station.segment;
  if (!known && static_cast<int>(stations_.size()) >= options_.max_segments) return false;
  const int64_t m = known ? sums->stations : 0;
  std::vector<Segment>::iterator seg = segments_.end();
  if (m > 0) {
    seg = FindOrOpenSegment(station.segment);
    if (seg == segments_.end()) return false;
  }
  if (!known) {
    // Room for every segment at the first one, so later segments do not reallocate.
    const auto at = sums - stations_.begin();
    if (stations_.capacity() == 0) stations_.reserve(static_cast<size_t>(options_.max_segments));
    StationSums fresh;
    fresh.id = station.segment;
    fresh.epoch = pair_count_;
    sums = stations_.insert(stations_.begin() + at, fresh);
  }

  // Frames of both orientations: X with hand H and camera C, Y with hand C^-1, camera H^-1.
  const Eigen::Isometry3d H = HandPose(setup, station.T_base_ee);
  const Eigen::Isometry3d& C = station.T_cam_ref;
  const Eigen::Isometry3d H_Y = C.inverse();
  const Eigen::Isometry3d C_Y = H.inverse();
  const Matrix9d P_j = Kron(C.linear(), H.linear().transpose());
  auto bring_to_now = [this](StationSums* s) {
    const double decay = DecayTo(s->epoch);
    if (decay != 1.0) {
      s->weight *= decay;
      s->ForEachMatrix([decay](auto& sum) { sum *= decay; });
    }
    s->epoch = pair_count_;
  };

  if (m > 0) {
    bring_to_now(&*sums);
    const double w = sums->weight;
    // 2 w I - S P_j^T - P_j S^T.
    const Matrix9d SP = sums->P.lazyProduct(P_j.transpose());
    Matrix9d d_rotation = -(SP + SP.transpose());
    d_rotation.diagonal().array() += 2.0 * w;
    const Matrix13d d_N_X = sums->X.PairBlock(H, C, w);
    const Matrix13d d_N_Y = sums->Y.PairBlock(H_Y, C_Y, w);
    AdvanceClock(m, w, &*seg);
    rotation_ += d_rotation;
    seg->N_X += d_N_X;
    seg->N_Y += d_N_Y;
  }

  // The station joins its segment's sums with weight 1 at the epoch just after its pairs.
  bring_to_now(&*sums);
  ++sums->stations;
  sums->weight += 1.0;
  sums->P += P_j;
  sums->X.Add(H, C);
  sums->Y.Add(H_Y, C_Y);
  return true;
}

int64_t KroneckerAccumulator::StationCount(int segment) const {
  const auto it = std::lower_bound(stations_.begin(), stations_.end(), segment,
                                   [](const StationSums& s, int key) { return s.id < key; });
  return it != stations_.end() && it->id == segment ? it->stations : 0;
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
  w.Put<uint32_t>(static_cast<uint32_t>(segments_.size()));
  for (const Segment& s : segments_) {
    w.Put<int32_t>(s.id);
    w.Put<int64_t>(s.epoch);
    w.Put<double>(s.weight);
    w.PutMatrix(s.N_X);
    w.PutMatrix(s.N_Y);
  }
  w.Put<uint32_t>(static_cast<uint32_t>(stations_.size()));
  for (const StationSums& s : stations_) {
    w.Put<int32_t>(s.id);
    w.Put<int64_t>(s.epoch);
    w.Put<int64_t>(s.stations);
    w.Put<double>(s.weight);
    s.ForEachMatrix([&w](const auto& m) { w.PutMatrix(m); });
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
      !r.GetMatrix(&restored.rotation_) || !r.Get(&n_segments)) {
    return fail("truncated header");
  }
  restored.options_.max_segments = max_segments;
  try {
    restored.options_.Validate();
  } catch (const std::invalid_argument& e) {
    return fail(std::string("bad options: ") + e.what());
  }
  if (restored.pair_count_ < 0 || !(restored.weight_ >= 0.0) ||
      !std::isfinite(restored.weight_) || !restored.rotation_.allFinite()) {
    return fail("negative or non-finite pair count, weight or rotation block");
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

  uint32_t n_station_sums = 0;
  if (!r.Get(&n_station_sums)) return fail("truncated station sums");
  if (n_station_sums > static_cast<uint32_t>(max_segments)) {
    return fail("station segment count " + std::to_string(n_station_sums) +
                " exceeds max_segments");
  }
  restored.stations_.resize(n_station_sums);
  for (StationSums& s : restored.stations_) {
    bool ok = r.Get(&s.id) && r.Get(&s.epoch) && r.Get(&s.stations) && r.Get(&s.weight);
    bool finite = std::isfinite(s.weight);
    s.ForEachMatrix([&](auto& m) {
      ok = ok && r.GetMatrix(&m);
      finite = finite && m.allFinite();
    });
    if (!ok) return fail("truncated station sums");
    if (!finite) {
      return fail("non-finite value in the station sums of segment " + std::to_string(s.id));
    }
    // Station weights decay from 1, so their sum lies in [0, stations].
    if (s.epoch < 0 || s.epoch > restored.pair_count_ || s.stations < 1 ||
        !(s.weight >= 0.0 && s.weight <= static_cast<double>(s.stations))) {
      return fail("station sums of segment " + std::to_string(s.id) + " have epoch " +
                  std::to_string(s.epoch) + ", " + std::to_string(s.stations) +
                  " stations and weight " + std::to_string(s.weight) + " (pair count " +
                  std::to_string(restored.pair_count_) + ")");
    }
    if (&s != &restored.stations_.front() && (&s - 1)->id >= s.id) {
      return fail("station segment ids not strictly increasing at " + std::to_string(s.id));
    }
  }
  if (!r.AtEnd()) return fail("trailing bytes");
  *this = std::move(restored);
  return true;
}

}  // namespace handeye::core
