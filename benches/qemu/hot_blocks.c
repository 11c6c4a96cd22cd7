/* A QEMU TCG plugin counting the guest instructions of each translated block (inline adds, one
 * counter per block), written at exit as "ADDRESS COUNT" lines to $HOT_OUT (default hot.txt):
 * what benches/qemu/profile.sh turns into instructions per function. Plugin API version 1
 * (QEMU 7.x), its few declarations written out as in insn_count.c. */
#include <inttypes.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
typedef uint64_t qemu_plugin_id_t;
struct qemu_plugin_tb; struct qemu_info_t;
enum qemu_plugin_op { QEMU_PLUGIN_INLINE_ADD_U64 };
typedef void (*tb_trans_cb)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*udata_cb)(qemu_plugin_id_t id, void *userdata);
void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, tb_trans_cb cb);
void qemu_plugin_register_vcpu_tb_exec_inline(struct qemu_plugin_tb *tb, enum qemu_plugin_op op, void *ptr, uint64_t imm);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
uint64_t qemu_plugin_tb_vaddr(const struct qemu_plugin_tb *tb);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, udata_cb cb, void *userdata);
__attribute__((visibility("default"))) int qemu_plugin_version = 1;
struct rec { uint64_t va, n, count; struct rec *next; };
static struct rec *head;
static void translated(qemu_plugin_id_t id, struct qemu_plugin_tb *tb) {
  struct rec *r = calloc(1, sizeof *r); r->va = qemu_plugin_tb_vaddr(tb); r->n = qemu_plugin_tb_n_insns(tb);
  r->next = head; head = r;
  qemu_plugin_register_vcpu_tb_exec_inline(tb, QEMU_PLUGIN_INLINE_ADD_U64, &r->count, r->n);
}
static void at_exit(qemu_plugin_id_t id, void *u) {
  FILE *f = fopen(getenv("HOT_OUT") ? getenv("HOT_OUT") : "hot.txt", "w");
  for (struct rec *r = head; r; r = r->next) if (r->count) fprintf(f, "%" PRIx64 " %" PRIu64 "\n", r->va, r->count);
  fclose(f);
}
__attribute__((visibility("default"))) int qemu_plugin_install(qemu_plugin_id_t id, const struct qemu_info_t *info, int argc, char **argv) {
  qemu_plugin_register_vcpu_tb_trans_cb(id, translated); qemu_plugin_register_atexit_cb(id, at_exit, NULL); return 0; }
