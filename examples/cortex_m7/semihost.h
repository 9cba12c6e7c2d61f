/* ARM semihosting (ARM IHI 0087, "Semihosting for AArch32 and AArch64"): the two operations the
   harness needs, through the Thumb trap BKPT 0xAB that QEMU serves with
   -semihosting-config enable=on,target=native. No libc stdio is linked. */
#ifndef SEMIHOST_H
#define SEMIHOST_H

/* Writes the NUL-terminated string s to the host's stdout (SYS_WRITE0, 0x04). */
void semihost_write0(const char* s);

/* Ends the emulation with the given exit status (SYS_EXIT_EXTENDED, 0x20, reason
   ADP_Stopped_ApplicationExit); does not return. */
void semihost_exit(int status) __attribute__((noreturn));

#endif /* SEMIHOST_H */
