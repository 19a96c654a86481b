// visp_servo: ViSP 3.5's own Tahri-Chaumette 2005 servo from the initial
// poses of a moment-servo sweep, to measure our baseline against its
// authors' implementation.
//
// This program only *calls* ViSP's public API (Debian libvisp-dev 3.5); it
// contains no ViSP code. Per pose it builds vpMomentCommon and
// vpFeatureMomentCommon for the current and the desired view (x_n, y_n, a_n,
// two vpFeatureMomentCInvariant rows chosen by mask, alpha), a vpServo
// EYEINHAND_CAMERA with lambda 0.6 and a free-flying vpSimulatorCamera with
// 50 ms steps. The image is the exact projection of the target's outline
// (a DENSE_POLYGON moment object), on the JAI CM-030 GE with an 8 mm lens.
//
// The stop rules are moment-servo's, applied to ViSP's error vector
// (crates/core/src/servo/mod.rs, StopRules): converged when every component
// of e, in units of its tolerance, stays below 1 for 3 steps (tested first);
// left_field_of_view when a vertex comes within --margin px of the border
// (0: a vertex leaves the image) or the camera is behind the target's plane; diverged beyond 10 times the starting
// scaled error; timeout at 40 s. ViSP's exceptions end a run as `exception`.
// Success is the final pose within 1 mm and 1 deg of the desired pose
// (modulo a half turn about the normal for a centrally symmetric target),
// whatever stopped the run, as in `moment-servo sweep`.
//
// Usage:
//   visp_servo TARGET.poly RUNS.csv [--invariants c4,c6|c9,c10|sx,sy]
//              [--interaction current|desired|mean] [--plane true|desired]
//              [--saturate] [--margin PX] [--symmetric] [--fix-lxn] [--n N]
//
// RUNS.csv is a sweep's runs.csv: each index's depth_m, tilt_deg,
// tilt_dir_deg, roll_deg, u_px, v_px give its initial pose, drawn as
// moment_servo_core::sweep::initial_pose draws it. Output on stdout, one CSV
// row per pose: index,reason,time_s,pose_error_mm,pose_error_deg,success.

#include <visp3/core/vpConfig.h>
#include <visp3/core/vpExponentialMap.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpMomentCInvariant.h>
#include <visp3/core/vpMomentCommon.h>
#include <visp3/core/vpMomentObject.h>
#include <visp3/core/vpPoint.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureMomentCommon.h>
#include <visp3/vs/vpServo.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace {

// The camera of Intrinsics::default(): 656 x 494 pixels of 7.4 um, f = 8 mm,
// principal point at ((w - 1)/2, (h - 1)/2).
const double PX = 8e-3 / 7.4e-6, U0 = 327.5, V0 = 246.5, W = 656.0, H = 494.0;
const double ZD = 0.1, LAMBDA = 0.6, DT = 0.05, TIMEOUT_S = 40.0;
const double TOL_CENTROID_PX = 0.05, TOL_AREA_REL = 2e-4, TOL_ANGLE_DEG = 0.01, TOL_INVARIANT = 1e-4;

struct XY { double x, y; };

std::vector<XY> readPoly(const char *path)
{
  std::ifstream f(path);
  if (!f) { std::fprintf(stderr, "cannot open %s\n", path); std::exit(2); }
  std::vector<XY> v;
  std::string line;
  while (std::getline(f, line)) {
    size_t p = line.find_first_not_of(" \t\r");
    if (p == std::string::npos || line[p] == '#') continue;
    std::istringstream is(line);
    XY q;
    if (!(is >> q.x >> q.y)) { std::fprintf(stderr, "%s: bad line: %s\n", path, line.c_str()); std::exit(2); }
    v.push_back(q);
  }
  if (v.size() >= 2 && v.front().x == v.back().x && v.front().y == v.back().y) v.pop_back();
  if (v.size() < 3) { std::fprintf(stderr, "%s: need >= 3 vertices\n", path); std::exit(2); }
  return v;
}

struct Pose { int index; double depth, tilt, dir, roll, u, v; };

std::vector<Pose> readPoses(const char *path)
{
  std::ifstream f(path);
  if (!f) { std::fprintf(stderr, "cannot open %s\n", path); std::exit(2); }
  std::string line;
  std::getline(f, line);
  if (line.rfind("index,method,depth_m,tilt_deg,tilt_dir_deg,roll_deg,u_px,v_px,", 0) != 0) {
    std::fprintf(stderr, "%s: not a sweep runs.csv\n", path);
    std::exit(2);
  }
  std::vector<Pose> out;
  std::map<int, bool> seen;
  while (std::getline(f, line)) {
    std::vector<std::string> c;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) c.push_back(cell);
    if (c.size() != 14) { std::fprintf(stderr, "%s: bad row: %s\n", path, line.c_str()); std::exit(2); }
    Pose p;
    p.index = std::atoi(c[0].c_str());
    if (seen[p.index]) continue;
    seen[p.index] = true;
    p.depth = std::atof(c[2].c_str()); p.tilt = std::atof(c[3].c_str()); p.dir = std::atof(c[4].c_str());
    p.roll = std::atof(c[5].c_str()); p.u = std::atof(c[6].c_str()); p.v = std::atof(c[7].c_str());
    out.push_back(p);
  }
  return out;
}

// c_T_o of a pose: cd_R_c = Rz(roll) R(axis(dir), tilt), the centre seen at (u, v) at the depth.
vpHomogeneousMatrix cMoOf(const Pose &p)
{
  const double d2r = M_PI / 180.0;
  vpThetaUVector rz(0, 0, p.roll * d2r);
  vpThetaUVector ra(std::cos(p.dir * d2r) * p.tilt * d2r, std::sin(p.dir * d2r) * p.tilt * d2r, 0);
  vpRotationMatrix cdRc = vpRotationMatrix(rz) * vpRotationMatrix(ra);
  double x = (p.u - U0) / PX, y = (p.v - V0) / PX;
  vpHomogeneousMatrix M;
  M.buildFrom(vpTranslationVector(p.depth * x, p.depth * y, p.depth), cdRc.t());
  return M;
}

// The projected outline, and the smallest distance of a vertex to the border (px).
bool project(const std::vector<XY> &obj, const vpHomogeneousMatrix &cMo, std::vector<vpPoint> &pts, double &margin)
{
  pts.clear();
  margin = 1e300;
  // The camera behind the target's plane sees no outline (as moment-servo's border_distance_px).
  if (!(cMo[0][2] * cMo[0][3] + cMo[1][2] * cMo[1][3] + cMo[2][2] * cMo[2][3] > 0)) return false;
  for (const XY &q : obj) {
    vpColVector P(4);
    P[0] = q.x; P[1] = q.y; P[2] = 0; P[3] = 1;
    vpColVector c = cMo * P;
    if (!(c[2] > 1e-3)) return false;
    double x = c[0] / c[2], y = c[1] / c[2];
    double u = U0 + PX * x, v = V0 + PX * y;
    margin = std::min(margin, std::min(std::min(u + 0.5, W - 0.5 - u), std::min(v + 0.5, H - 0.5 - v)));
    vpPoint pt;
    pt.set_x(x);
    pt.set_y(y);
    pts.push_back(pt);
  }
  // ViSP integrates with the shoelace sign; keep m00 > 0.
  double s = 0;
  for (size_t k = 0; k < pts.size(); ++k) {
    const vpPoint &a = pts[(k + pts.size() - 1) % pts.size()], &b = pts[k];
    s += a.get_x() * b.get_y() - b.get_x() * a.get_y();
  }
  if (s < 0) std::reverse(pts.begin(), pts.end());
  return true;
}

void poseError(const vpHomogeneousMatrix &cMo, const vpHomogeneousMatrix &cdMo, bool symmetric, double &mm, double &deg)
{
  vpHomogeneousMatrix cdMc = cdMo * cMo.inverse();
  mm = cdMc.getTranslationVector().frobeniusNorm() * 1e3;
  deg = vpThetaUVector(cdMc.getRotationMatrix()).getTheta() * 180.0 / M_PI;
  if (symmetric) {
    vpHomogeneousMatrix half;
    half.buildFrom(vpTranslationVector(0, 0, 0), vpThetaUVector(0, 0, M_PI));
    vpHomogeneousMatrix cdMc2 = cdMo * (cMo * half).inverse();
    double d2 = vpThetaUVector(cdMc2.getRotationMatrix()).getTheta() * 180.0 / M_PI;
    if (d2 < deg) {
      deg = d2;
      mm = cdMc2.getTranslationVector().frobeniusNorm() * 1e3;
    }
  }
}

struct Options {
  unsigned mask = (1 << 8) | (1 << 9);
  vpServo::vpServoIteractionMatrixType interaction = vpServo::CURRENT;
  bool truePlane = true, saturate = false, symmetric = false, fixLxn = false;
  double margin = 0.0;
  int n = -1;
};

void runOne(const std::vector<XY> &target, const Pose &p, const Options &o)
{
  vpHomogeneousMatrix cdMo;
  cdMo.buildFrom(vpTranslationVector(0, 0, ZD), vpThetaUVector(0, 0, 0));
  vpHomogeneousMatrix cMo = cMoOf(p);
  std::vector<vpPoint> pts;
  double margin;
  const char *reason = "timeout";
  int k = 0;
  // II_1 = (mu20 - mu02)^2 + 4 mu11^2 of the last view, for the diagnosis
  // of ViSP's exceptions: its S_x, S_y rows divide a vpMatrix by II_1, and
  // vpMatrix::operator/ throws for any divisor below DBL_EPSILON.
  double lastII1 = NAN;
  auto noteII1 = [&](vpMomentCommon &db) {
    bool found = false;
    const vpMomentCInvariant &ci = static_cast<const vpMomentCInvariant &>(db.get("vpMomentCInvariant", found));
    if (found) lastII1 = ci.getII(1);
  };
  try {
    project(target, cdMo, pts, margin);
    vpMomentObject dst(6);
    dst.setType(vpMomentObject::DENSE_POLYGON);
    dst.fromVector(pts);
    vpMomentObject cur(6);
    cur.setType(vpMomentObject::DENSE_POLYGON);
    vpMomentCommon mdbDst(vpMomentCommon::getSurface(dst), vpMomentCommon::getMu3(dst), vpMomentCommon::getAlpha(dst), ZD);
    vpMomentCommon mdbCur(vpMomentCommon::getSurface(dst), vpMomentCommon::getMu3(dst), vpMomentCommon::getAlpha(dst), ZD);
    vpFeatureMomentCommon fDst(mdbDst), fCur(mdbCur);
    mdbDst.updateAll(dst);
    fDst.updateAll(0, 0, 1.0 / ZD);
    if (!project(target, cMo, pts, margin)) throw vpException(vpException::fatalError, "behind the camera");
    cur.fromVector(pts);
    mdbCur.updateAll(cur);
    noteII1(mdbCur);
    fCur.updateAll(0, 0, 1.0 / ZD);

    vpServo task;
    task.setServo(vpServo::EYEINHAND_CAMERA);
    task.setInteractionMatrixType(o.interaction);
    task.setLambda(LAMBDA);
    task.addFeature(fCur.getFeatureGravityNormalized(), fDst.getFeatureGravityNormalized());
    task.addFeature(fCur.getFeatureAn(), fDst.getFeatureAn());
    task.addFeature(fCur.getFeatureCInvariant(), fDst.getFeatureCInvariant(), o.mask);
    task.addFeature(fCur.getFeatureAlpha(), fDst.getFeatureAlpha());

    vpSimulatorCamera robot;
    robot.setSamplingTime(DT);
    // vpRobot saturates each axis by default (and says so on stdout); the
    // saturation, if any, is ours (--saturate), the same on both sides.
    robot.setMaxTranslationVelocity(1e9);
    robot.setMaxRotationVelocity(1e9);
    vpHomogeneousMatrix wMc = robot.getPosition();
    vpHomogeneousMatrix wMo = wMc * cMo;
    const double tolXY = TOL_CENTROID_PX / PX * ZD, tolA = TOL_AREA_REL * ZD / 2.0, tolAng = TOL_ANGLE_DEG * M_PI / 180.0;
    const double tol[6] = {tolXY, tolXY, tolA, TOL_INVARIANT, TOL_INVARIANT, tolAng};
    double start = -1;
    int settled = 0;
    const int maxSteps = (int)std::ceil(TIMEOUT_S / DT);
    for (k = 0; k <= maxSteps; ++k) {
      wMc = robot.getPosition();
      cMo = wMc.inverse() * wMo;
      if (!project(target, cMo, pts, margin)) { reason = "left_field_of_view"; break; }
      cur.fromVector(pts);
      mdbCur.updateAll(cur);
      noteII1(mdbCur);
      double plane[3] = {0, 0, 1.0 / ZD};
      if (o.truePlane) {
        // 1/Z = A x + B y + C of the object plane n . X = d in the camera frame.
        vpColVector n(3);
        for (int r = 0; r < 3; ++r) n[r] = cMo[r][2];
        double d = n[0] * cMo[0][3] + n[1] * cMo[1][3] + n[2] * cMo[2][3];
        for (int r = 0; r < 3; ++r) plane[r] = n[r] / d;
      }
      fCur.updateAll(plane[0], plane[1], plane[2]);
      vpColVector v = task.computeControlLaw();
      vpColVector e = task.getError();
      if (o.fixLxn) {
        // ViSP 3.5's L_xn has -A x_n in its v_x entry where the exact one
        // has -A x_n / 2 (tools/visp-golden/README.md): correct that one
        // entry of vpServo's own L and invert as vpServo does
        // (vpMatrix::pseudoInverse with its default threshold 1e-6).
        vpMatrix L = task.L;
        double A = plane[0];
        double xn = fCur.getFeatureGravityNormalized().get_s()[0];
        L[0][0] += A * xn / 2.0;
        v = -LAMBDA * (L.pseudoInverse(1e-6) * e);
      }
      if (e.size() != 6) throw vpException(vpException::dimensionError, "the error has not 6 rows");
      double amax = 0, norm2 = 0;
      for (int r = 0; r < 6; ++r) {
        double s = e[r] / tol[r];
        amax = std::max(amax, std::fabs(s));
        norm2 += s * s;
      }
      double norm = std::sqrt(norm2);
      if (start < 0) start = norm;
      settled = amax < 1.0 ? settled + 1 : 0;
      if (settled >= 3) { reason = "converged"; break; }
      if (margin < o.margin) { reason = "left_field_of_view"; break; }
      if (norm > 10.0 * std::max(start, 1.0)) { reason = "diverged"; break; }
      if (k == maxSteps) { reason = "timeout"; break; }
      if (o.saturate) {
        double lin = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        double ang = std::sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5]);
        double s = 1.0;
        if (lin > 0) s = std::min(s, 0.1 / lin);
        if (ang > 0) s = std::min(s, 0.8 / ang);
        v *= s;
      }
      for (unsigned r = 0; r < 6; ++r)
        if (!std::isfinite(v[r])) throw vpException(vpException::fatalError, "non-finite twist");
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
    }
  } catch (const vpException &ex) {
    reason = "exception";
    std::fprintf(stderr, "pose %d, step %d: %s (II_1 = %.3e, DBL_EPSILON = %.3e)\n", p.index, k, ex.getMessage(), lastII1,
                 std::numeric_limits<double>::epsilon());
  }
  double mm, deg;
  poseError(cMo, cdMo, o.symmetric, mm, deg);
  bool success = mm <= 1.0 && deg <= 1.0;
  std::printf("%d,%s,%.2f,%.6f,%.6f,%s\n", p.index, reason, k * DT, mm, deg, success ? "true" : "false");
  std::fflush(stdout);
}

} // namespace

int main(int argc, char **argv)
{
  if (argc < 3) {
    std::fprintf(stderr,
                 "usage: visp_servo TARGET.poly RUNS.csv [--invariants c4,c6|c9,c10|sx,sy] "
                 "[--interaction current|desired|mean] [--plane true|desired] [--saturate] [--margin PX] "
                 "[--symmetric] [--fix-lxn] [--n N]\n");
    return 2;
  }
  Options o;
  for (int i = 3; i < argc; ++i) {
    std::string a = argv[i];
    auto val = [&](void) -> std::string {
      if (i + 1 >= argc) { std::fprintf(stderr, "%s needs a value\n", a.c_str()); std::exit(2); }
      return argv[++i];
    };
    if (a == "--invariants") {
      std::string v = val();
      if (v == "c4,c6") o.mask = (1 << 3) | (1 << 5);
      else if (v == "c9,c10") o.mask = (1 << 8) | (1 << 9);
      else if (v == "sx,sy") o.mask = vpFeatureMomentCInvariant::selectSx() | vpFeatureMomentCInvariant::selectSy();
      else { std::fprintf(stderr, "--invariants: c4,c6, c9,c10 or sx,sy\n"); return 2; }
    } else if (a == "--interaction") {
      std::string v = val();
      if (v == "current") o.interaction = vpServo::CURRENT;
      else if (v == "desired") o.interaction = vpServo::DESIRED;
      else if (v == "mean") o.interaction = vpServo::MEAN;
      else { std::fprintf(stderr, "--interaction: current, desired or mean\n"); return 2; }
    } else if (a == "--plane") {
      std::string v = val();
      if (v == "true") o.truePlane = true;
      else if (v == "desired") o.truePlane = false;
      else { std::fprintf(stderr, "--plane: true or desired\n"); return 2; }
    } else if (a == "--saturate") o.saturate = true;
    else if (a == "--symmetric") o.symmetric = true;
    else if (a == "--fix-lxn") o.fixLxn = true;
    else if (a == "--margin") o.margin = std::atof(val().c_str());
    else if (a == "--n") o.n = std::atoi(val().c_str());
    else { std::fprintf(stderr, "unknown option %s\n", a.c_str()); return 2; }
  }
  std::vector<XY> target = readPoly(argv[1]);
  std::vector<Pose> poses = readPoses(argv[2]);
  std::printf("index,reason,time_s,pose_error_mm,pose_error_deg,success\n");
  int done = 0;
  for (const Pose &p : poses) {
    if (o.n >= 0 && done >= o.n) break;
    runOne(target, p, o);
    ++done;
  }
  return 0;
}
