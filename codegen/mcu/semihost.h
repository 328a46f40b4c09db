/* ARM semihosting (bkpt 0xAB) for the QEMU harness: console, files, exit. */
#ifndef CNDSC_SEMIHOST_H
#define CNDSC_SEMIHOST_H

#include <stdint.h>

int sh_open(const char *path, int mode); /* mode: 1 = "rb", 5 = "wb"; returns a handle or -1 */
int sh_close(int fh);
long sh_read(int fh, void *buf, long len);        /* bytes read */
long sh_write(int fh, const void *buf, long len); /* bytes written */
void sh_puts(const char *s);
void sh_put_int(long v);
void sh_exit(int status) __attribute__((noreturn));

#endif
