/* The check of fmuResourceLocation that the build adds to pythonfmu 0.7.0's Linux binary
   (flexcosim/packaging/pythonfmu_patch.py, RESOURCES_CHECK: the bytes of this file assembled with
   `as --64` and `objcopy -O binary -j .text`; tests/build/test_pythonfmu_patch.py assembles it
   again and compares). fmi2Instantiate jumps here first (rdi instanceName, rcx
   fmuResourceLocation, r8 the callbacks, 8(%rsp) loggingOn). The binary cannot survive a
   location that is not the unzipped FMU's resources folder: NULL aborts (std::logic_error),
   "", an http URI, the unzip root or a missing folder crash it. Accepted: "file://" and a
   path, or a bare absolute path, naming a folder that holds slavemodule.txt (open with
   O_DIRECTORY, faccessat, close: raw system calls, the binary imports no file functions);
   a location with a '%' is left to the binary (it decodes %20). Then the three pushes the
   jump replaced and a jump back. Otherwise one line on standard error, the same line to the
   host's logger at fmi2Error if loggingOn, and NULL. */
    .text
    .org 0
check:
    test %rcx,%rcx
    jz bad
    mov %rcx,%r10
    cmpb $0x2f,(%rcx)
    je 2f
    lea prefix(%rip),%rax
1:  movzbl (%rax),%r11d
    test %r11d,%r11d
    jz 2f
    cmpb %r11b,(%r10)
    jne bad
    inc %rax
    inc %r10
    jmp 1b
2:  mov %r10,%rax
3:  movzbl (%rax),%r11d
    test %r11d,%r11d
    jz 4f
    cmp $0x25,%r11d
    je good
    inc %rax
    jmp 3b
4:  push %rdi
    push %rsi
    push %rdx
    push %rcx
    push %r8
    push %r9
    mov %r10,%rdi
    mov $0x10000,%esi
    mov $2,%eax
    syscall
    test %rax,%rax
    js 5f
    push %rax
    mov %rax,%rdi
    lea module(%rip),%rsi
    xor %edx,%edx
    mov $269,%eax
    syscall
    pop %rdi
    push %rax
    mov $3,%eax
    syscall
    pop %rax
5:  pop %r9
    pop %r8
    pop %rcx
    pop %rdx
    pop %rsi
    pop %rdi
    test %rax,%rax
    jnz bad
good:
    push %r15
    push %r14
    push %r13
    .byte 0xe9
    .long 0          # jmp back: rel32 filled in by the patch table
bad:
    push %rdi
    push %r8
    mov $1,%eax
    mov $2,%edi
    lea message(%rip),%rsi
    mov $(newline-message-1),%edx
    syscall
    mov $1,%eax
    mov $2,%edi
    lea newline(%rip),%rsi
    mov $1,%edx
    syscall
    pop %r8
    pop %rdi
    cmpl $0,8(%rsp)
    je 6f
    test %r8,%r8
    jz 6f
    mov (%r8),%rax
    test %rax,%rax
    jz 6f
    sub $8,%rsp
    mov %rdi,%rsi
    mov 32(%r8),%rdi
    mov $3,%edx
    lea category(%rip),%rcx
    lea message(%rip),%r8
    mov %rax,%r11
    xor %eax,%eax
    call *%r11
    add $8,%rsp
6:  xor %eax,%eax
    ret
prefix:   .asciz "file://"
module:   .asciz "slavemodule.txt"
category: .asciz "logStatusError"
message:  .ascii "fmi2Instantiate: fmuResourceLocation is not the file:// URI of the unzipped FMU's resources folder"
          .byte 0
newline:  .byte 10
