// Reads an armcal Manus export the way Manus reads it and prints Manus's forward kinematics.
//
// The reading follows manus-project/manus `src/manipulator.cpp` (`parse_description`,
// `parse_joint`: yaml-cpp, `as<string>`, `as<float>`, degrees converted with DEGREE_TO_RADIAN into
// float fields) and the servo file reader of `manus-openservo` `src/main.cpp` (`parse_bindings`:
// the `motors:` key, `id`, `min`, `max`, `center` `as<int>`, `factor` `as<float>`), and the motor
// assignment of `load_description` (one motor per row that is not fixed, the gripper included;
// "Not enough motors in calibration data", "Unassigned motors remaining"). The forward kinematics
// is the chain `src/planner.cpp` builds with KDL: `rotation` rows `RotZ(q)·DH(a, α, d, 0)`,
// `translation` rows `TransZ(q)·DH(a, α, 0, θ)`, `fixed` rows `DH(a, α, d, θ)` and the gripper as
// a fixed row `DH(0, 0, grip, 0)`, with KDL's `Frame::DH(a, α, d, θ) = Rz(θ)·Tz(d)·Tx(a)·Rx(α)`.
// Joint values come from ticks as `scale_servo_to_joint` computes them, `(ticks − center)·factor`
// in float, without its rounding to 0.01 rad (a display rounding of Manus's driver, not part of
// the calibration).
//
// Usage: manus_check <manipulator.yaml> <servos.yaml> <ticks.csv>  (JSON on stdout)

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#define DEGREE_TO_RADIAN(X) ((X / 180) * M_PI)

enum JointType { ROTATION, TRANSLATION, FIXED, GRIPPER };

struct JointDescription {
    JointType type;
    float dh_theta, dh_alpha, dh_d, dh_a, dh_min, dh_max, dh_safe;
};

struct MotorData {
    int servo_id, AD_min, AD_max, AD_center;
    float factor;
};

static JointDescription parse_joint(const YAML::Node& node) {
    JointDescription joint = {FIXED, 0, 0, 0, 0, 0, 0, 0};
    std::string type = node["type"].as<std::string>();
    if (type == "rotation") {
        joint.type = ROTATION;
        joint.dh_alpha = DEGREE_TO_RADIAN(node["dh"]["alpha"].as<float>());
        joint.dh_d = node["dh"]["d"].as<float>();
        joint.dh_a = node["dh"]["a"].as<float>();
        joint.dh_min = DEGREE_TO_RADIAN(node["min"].as<float>());
        joint.dh_max = DEGREE_TO_RADIAN(node["max"].as<float>());
        joint.dh_safe = DEGREE_TO_RADIAN(node["safe"].as<float>());
        joint.dh_theta = joint.dh_safe;
    } else if (type == "translation") {
        joint.type = TRANSLATION;
        joint.dh_theta = DEGREE_TO_RADIAN(node["dh"]["theta"].as<float>());
        joint.dh_alpha = DEGREE_TO_RADIAN(node["dh"]["alpha"].as<float>());
        joint.dh_a = node["dh"]["a"].as<float>();
        joint.dh_min = node["min"].as<float>();
        joint.dh_max = node["max"].as<float>();
        joint.dh_safe = node["safe"].as<float>();
        joint.dh_d = joint.dh_safe;
    } else if (type == "fixed") {
        joint.type = FIXED;
        joint.dh_theta = DEGREE_TO_RADIAN(node["dh"]["theta"].as<float>());
        joint.dh_alpha = DEGREE_TO_RADIAN(node["dh"]["alpha"].as<float>());
        joint.dh_d = node["dh"]["d"].as<float>();
        joint.dh_a = node["dh"]["a"].as<float>();
    } else if (type == "gripper") {
        joint.type = GRIPPER;
        joint.dh_d = node["grip"].as<float>();
        joint.dh_min = node["min"].as<float>();
        joint.dh_max = node["max"].as<float>();
    } else {
        throw std::runtime_error("unknown joint type " + type);
    }
    return joint;
}

// A 4x4 homogeneous transform, row major.
struct Frame {
    double m[4][4];
};

static Frame identity() {
    Frame f = {{{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}}};
    return f;
}

static Frame mul(const Frame& a, const Frame& b) {
    Frame r;
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double s = 0;
            for (int k = 0; k < 4; k++) s += a.m[i][k] * b.m[k][j];
            r.m[i][j] = s;
        }
    return r;
}

// KDL Frame::DH(a, alpha, d, theta).
static Frame dh(double a, double alpha, double d, double theta) {
    double ct = cos(theta), st = sin(theta), ca = cos(alpha), sa = sin(alpha);
    Frame f = {{{ct, -st * ca, st * sa, a * ct}, {st, ct * ca, -ct * sa, a * st}, {0, sa, ca, d}, {0, 0, 0, 1}}};
    return f;
}

static std::string num(double v) {
    char buf[64];
    snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

int main(int argc, char** argv) {
    if (argc != 4) {
        std::cerr << "usage: manus_check <manipulator.yaml> <servos.yaml> <ticks.csv>" << std::endl;
        return 2;
    }
    try {
        YAML::Node doc = YAML::LoadFile(argv[1]);
        std::string name = doc["name"].as<std::string>();
        float version = doc["version"].as<float>();
        std::vector<JointDescription> joints;
        const YAML::Node& jn = doc["joints"];
        for (size_t i = 0; i < jn.size(); i++) joints.push_back(parse_joint(jn[i]));

        YAML::Node sdoc = YAML::LoadFile(argv[2]);
        const YAML::Node& ms = sdoc["motors"];
        std::vector<MotorData> motors;
        for (size_t i = 0; i < ms.size(); i++) {
            if (joints.size() <= i) throw std::runtime_error("Unable to parse manipulator bindings description");
            MotorData d;
            d.servo_id = ms[i]["id"].as<int>();
            d.AD_min = ms[i]["min"].as<int>();
            d.AD_max = ms[i]["max"].as<int>();
            d.AD_center = ms[i]["center"].as<int>();
            d.factor = ms[i]["factor"].as<float>();
            motors.push_back(d);
        }
        size_t j = 0;
        for (size_t i = 0; i < joints.size(); i++) {
            if (joints[i].type == FIXED) continue;
            if (j >= motors.size()) throw std::runtime_error("Not enough motors in calibration data.");
            j++;
        }
        if (j != motors.size()) throw std::runtime_error("Unassigned motors remaining.");

        std::ifstream tf(argv[3]);
        std::string line;
        std::vector<std::vector<int> > readings;
        while (std::getline(tf, line)) {
            if (line.empty() || line[0] == '#') continue;
            std::stringstream ss(line);
            std::string cell;
            std::vector<int> r;
            while (std::getline(ss, cell, ',')) r.push_back(std::stoi(cell));
            if (r.size() != motors.size()) throw std::runtime_error("a ticks line has not one value per motor");
            readings.push_back(r);
        }

        std::cout << "{\n  \"name\": \"" << name << "\",\n  \"version\": " << num(version) << ",\n  \"rows\": [\n";
        const char* names[] = {"rotation", "translation", "fixed", "gripper"};
        for (size_t i = 0; i < joints.size(); i++) {
            const JointDescription& d = joints[i];
            std::cout << "    {\"type\": \"" << names[d.type] << "\", \"theta\": " << num(d.dh_theta) << ", \"alpha\": "
                      << num(d.dh_alpha) << ", \"d\": " << num(d.dh_d) << ", \"a\": " << num(d.dh_a)
                      << ", \"min\": " << num(d.dh_min) << ", \"max\": " << num(d.dh_max) << "}"
                      << (i + 1 < joints.size() ? "," : "") << "\n";
        }
        std::cout << "  ],\n  \"motors\": [\n";
        for (size_t i = 0; i < motors.size(); i++) {
            const MotorData& m = motors[i];
            std::cout << "    {\"id\": " << m.servo_id << ", \"min\": " << m.AD_min << ", \"max\": " << m.AD_max
                      << ", \"center\": " << m.AD_center << ", \"factor\": " << num(m.factor) << "}"
                      << (i + 1 < motors.size() ? "," : "") << "\n";
        }
        std::cout << "  ],\n  \"ticks\": [\n";
        for (size_t r = 0; r < readings.size(); r++) {
            std::cout << "    [";
            for (size_t k = 0; k < readings[r].size(); k++) std::cout << (k ? ", " : "") << readings[r][k];
            std::cout << "]" << (r + 1 < readings.size() ? "," : "") << "\n";
        }
        std::cout << "  ],\n  \"fk_mm\": [\n";
        for (size_t r = 0; r < readings.size(); r++) {
            Frame f = identity();
            size_t k = 0;
            for (size_t i = 0; i < joints.size(); i++) {
                const JointDescription& d = joints[i];
                float q = 0;
                if (d.type != FIXED) {
                    q = (readings[r][k] - motors[k].AD_center) * motors[k].factor;
                    k++;
                }
                switch (d.type) {
                    case ROTATION: f = mul(f, dh(d.dh_a, d.dh_alpha, d.dh_d, q)); break;
                    case TRANSLATION: f = mul(f, dh(d.dh_a, d.dh_alpha, q, d.dh_theta)); break;
                    case GRIPPER:
                    case FIXED: f = mul(f, dh(d.dh_a, d.dh_alpha, d.dh_d, d.dh_theta)); break;
                }
            }
            std::cout << "    [" << num(f.m[0][3]) << ", " << num(f.m[1][3]) << ", " << num(f.m[2][3]) << "]"
                      << (r + 1 < readings.size() ? "," : "") << "\n";
        }
        std::cout << "  ]\n}\n";
    } catch (const std::exception& e) {
        std::cerr << "Exception: " << e.what() << std::endl;
        return 1;
    }
    return 0;
}
