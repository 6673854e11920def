// Exclusive scan of 4096 counters held 16 per invocation, in three serial levels
// (16 per invocation, 16 invocations, one invocation): a handful of barriers, no subgroup ops.
// After `block_scan`, the exclusive prefix of entry e is
//   local[e] + sh_part[e / 16] + sh_part2[e / 256], and sh_total holds the sum.
const uint SCAN_BLOCK = 4096u;
shared uint sh_part[256];
shared uint sh_part2[16];
shared uint sh_total;

void block_scan(uint t, uint own_sum) {
    sh_part[t] = own_sum;
    barrier();
    if (t < 16u) {
        uint s = 0u;
        for (uint j = 0u; j < 16u; j++) {
            uint x = sh_part[t * 16u + j];
            sh_part[t * 16u + j] = s;
            s += x;
        }
        sh_part2[t] = s;
    }
    barrier();
    if (t == 0u) {
        uint s = 0u;
        for (uint j = 0u; j < 16u; j++) {
            uint x = sh_part2[j];
            sh_part2[j] = s;
            s += x;
        }
        sh_total = s;
    }
    barrier();
}
