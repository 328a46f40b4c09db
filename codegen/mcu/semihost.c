#include "semihost.h"

static int call(int op, void *arg) {
  register int r0 __asm__("r0") = op;
  register void *r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static long length(const char *s) {
  long n = 0;
  while (s[n]) ++n;
  return n;
}

int sh_open(const char *path, int mode) {
  uintptr_t a[3] = {(uintptr_t)path, (uintptr_t)mode, (uintptr_t)length(path)};
  return call(0x01, a);
}

int sh_close(int fh) {
  uintptr_t a[1] = {(uintptr_t)fh};
  return call(0x02, a);
}

long sh_read(int fh, void *buf, long len) {
  uintptr_t a[3] = {(uintptr_t)fh, (uintptr_t)buf, (uintptr_t)len};
  return len - call(0x06, a); /* the call returns the bytes NOT read */
}

long sh_write(int fh, const void *buf, long len) {
  uintptr_t a[3] = {(uintptr_t)fh, (uintptr_t)buf, (uintptr_t)len};
  return len - call(0x05, a);
}

void sh_puts(const char *s) { call(0x04, (void *)s); }

void sh_put_int(long v) {
  char buf[24];
  int k = 22;
  unsigned long u = v < 0 ? (unsigned long)(-v) : (unsigned long)v;
  buf[23] = 0;
  do {
    buf[k--] = (char)('0' + u % 10);
    u /= 10;
  } while (u && k > 0);
  if (v < 0) buf[k--] = '-';
  sh_puts(&buf[k + 1]);
}

void sh_exit(int status) {
  /* SYS_EXIT: ADP_Stopped_ApplicationExit (QEMU exits 0), anything else exits 1 */
  call(0x18, (void *)(uintptr_t)(status == 0 ? 0x20026 : 0x20024));
  for (;;) {
  }
}
