/* Checks the build adds to pythonfmu 0.7.0's Linux binary after the resources check
   (flexcosim/packaging/pythonfmu_patch.py, INSTANCE_CHECKS, INSTANCE_MESSAGES: this file assembled
   with `as --64`, linked with .text at 0x38cc0 (the padding of the executable segment, after
   the resources check) and .rodata at 0x42790 (the padding of the read-only segment),
   `objcopy -O binary` of each; tests/test_pythonfmu_patch.py does it again and compares).
   The addresses below are pythonfmu 0.7.0's; the data at the end of .rodata (tag, guid,
   model) is written per FMU by the build.

   instantiate: fmi2Instantiate jumps here first. As the native glue (fmus/native/fmi2_glue.c)
     does, an fmuType other than co-simulation or a GUID (if not NULL) other than the
     modelDescription's gets NULL and one line, "<model> '<instance>': fmi2Instantiate: ...",
     on standard error and, if loggingOn, to the host's logger at fmi2Error (category
     logStatusError, '%' written "%%"). Otherwise it calls the resources check (which returns
     NULL or runs fmi2Instantiate proper) and marks a new instance with the FMU's tag (bytes
     12-15 of pythonfmu's 32-byte Fmi2Component are padding).
   free_instance: fmi2FreeInstance jumps here first. NULL, or an instance without the tag (freed,
     or not one of this FMU), is told on standard error as the native glue tells it and
     ignored; otherwise the tag is cleared and pythonfmu frees the instance. (FMI 2.0 leaves
     a second free undefined; the check holds while the allocator has not given the freed
     memory to something else, as in the native glue.)
   flush: handle_py_exception calls this instead of clearLogBuffer: it fetches the exception
     first (PyErr_Fetch into handle_py_exception's own three slots, whose later PyErr_Fetch
     the build removes), so that the host's logger is called with no exception set (Python
     3.13 refuses to run a Python logger otherwise), then flushes the log messages. An
     exception the glue raised after logging its line (its FmiCallError, and a message was
     flushed) is dropped: the binary's message then ends in "unknown error", which its log
     filter skips; any other exception stays for the binary's message (with its repr), as
     does the glue's when nothing was flushed (at fmi2Instantiate there is no queue yet). */
    .set FMI2_INSTANTIATE_BODY, 0x1a86a   /* fmi2Instantiate after its three pushes */
    .set FMI2_FREE_INSTANCE_BODY, 0x17afd /* fmi2FreeInstance after its test of NULL */
    .set RESOURCES_CHECK, 0x38b20         /* flexcosim/packaging/pythonfmu_resources_check.S */
    .set PYERR_FETCH, 0x14be0             /* PLT entries */
    .set CLEAR_LOG_BUFFER, 0x146c0
    .set PY_DEALLOC, 0x14520
    .text
instantiate:
    lea type_problem(%rip),%rax
    cmp $1,%esi
    jne refuse
    test %rdx,%rdx
    jz 2f
    lea guid(%rip),%r10
    mov %rdx,%r11
1:  movzbl (%r11),%eax
    cmp %al,(%r10)
    jne 3f
    inc %r10
    inc %r11
    test %eax,%eax
    jnz 1b
2:  push %rbx
    mov 16(%rsp),%eax
    sub $8,%rsp
    push %rax                 /* loggingOn again, above the return address of the call */
    call RESOURCES_CHECK
    add $16,%rsp
    test %rax,%rax
    jz 4f
    mov tag(%rip),%ebx
    mov %ebx,12(%rax)
4:  pop %rbx
    ret
3:  lea guid_problem(%rip),%rax
refuse:                       /* rax: the problem; rdi, r8, 8(%rsp): name, callbacks, loggingOn */
    push %rbx
    push %rbp
    push %r12
    push %r13
    sub $0xc08,%rsp
    mov %rax,%rbp
    lea empty(%rip),%rbx
    test %rdi,%rdi
    cmovnz %rdi,%rbx
    mov %r8,%r12
    mov 0xc30(%rsp),%r13d
    mov %rsp,%rdi
    lea 0x3f0(%rsp),%rdx
    xor %ecx,%ecx
    lea model(%rip),%rsi
    call append
    lea open_quote(%rip),%rsi
    call append
    mov %rbx,%rsi
    call append
    lea close_quote(%rip),%rsi
    call append
    mov %rbp,%rsi
    call append
    movb $10,(%rdi)
    mov %rdi,%rbp
    lea 1(%rdi),%rdx
    sub %rsp,%rdx
    mov %rsp,%rsi
    mov $2,%edi
    mov $1,%eax
    syscall
    movb $0,(%rbp)
    test %r13d,%r13d
    jz 5f
    test %r12,%r12
    jz 5f
    cmpq $0,(%r12)
    je 5f
    lea 0x400(%rsp),%rdi
    lea 0xbf0(%rsp),%rdx
    mov $1,%ecx
    mov %rsp,%rsi
    call append
    movb $0,(%rdi)
    mov 32(%r12),%rdi
    mov %rbx,%rsi
    mov $3,%edx
    lea category(%rip),%rcx
    lea 0x400(%rsp),%r8
    xor %eax,%eax
    call *(%r12)
5:  add $0xc08,%rsp
    pop %r13
    pop %r12
    pop %rbp
    pop %rbx
    xor %eax,%eax
    ret
append:                       /* copy rsi to rdi while rdi < rdx; ecx: double each '%' */
    movzbl (%rsi),%eax
    test %eax,%eax
    jz 7f
    cmp %rdx,%rdi
    jae 7f
    test %ecx,%ecx
    jz 6f
    cmp $0x25,%eax
    jne 6f
    mov %al,(%rdi)
    inc %rdi
6:  mov %al,(%rdi)
    inc %rdi
    inc %rsi
    jmp append
7:  ret
free_instance:
    lea no_instance(%rip),%rsi
    test %rdi,%rdi
    jz 8f
    lea not_live(%rip),%rsi
    mov tag(%rip),%eax
    cmp %eax,12(%rdi)
    jne 8f
    movl $0,12(%rdi)
    jmp FMI2_FREE_INSTANCE_BODY
8:  push %rsi
    lea model(%rip),%rsi
    call write_line
    lea free_called(%rip),%rsi
    call write_line
    pop %rsi
write_line:                   /* write rsi (NUL-terminated) to standard error */
    mov %rsi,%rdx
9:  cmpb $0,(%rdx)
    je 10f
    inc %rdx
    jmp 9b
10: sub %rsi,%rdx
    mov $2,%edi
    mov $1,%eax
    syscall
    ret
flush:
    push %rbx
    mov %rdi,%rbx
    lea 0x38(%rsp),%rdi       /* handle_py_exception's 0x28(%rsp), 0x30(%rsp), 0x38(%rsp) */
    lea 0x40(%rsp),%rsi
    lea 0x48(%rsp),%rdx
    call PYERR_FETCH
    mov %rbx,%rdi
    call CLEAR_LOG_BUFFER
    mov 0x98(%rbx),%rax       /* logStrBuffer: a string per message flushed */
    cmp 0xa0(%rbx),%rax
    je 11f
    mov 0x38(%rsp),%rax
    test %rax,%rax
    jz 11f
    mov 0x18(%rax),%rax       /* tp_name */
    movabs $0x456c6c6143696d46,%rcx  /* "FmiCallE" */
    cmp %rcx,(%rax)
    jne 11f
    cmpl $0x726f7272,8(%rax)  /* "rror" */
    jne 11f
    cmpb $0,12(%rax)
    jne 11f
    mov 0x40(%rsp),%rdi
    movq $0,0x40(%rsp)
    test %rdi,%rdi
    jz 11f
    mov (%rdi),%eax           /* Py_DECREF, as the binary inlines it */
    test %eax,%eax
    js 11f
    sub $1,%eax
    mov %eax,(%rdi)
    jnz 11f
    call PY_DEALLOC
11: pop %rbx
    ret
    .section .rodata
type_problem: .asciz "fmi2Instantiate: only co-simulation is supported"
guid_problem: .asciz "fmi2Instantiate: the GUID does not match this FMU's modelDescription.xml"
open_quote:   .asciz " '"
close_quote:  .asciz "': "
category:     .asciz "logStatusError"
free_called:  .ascii ": fmi2FreeInstance called with "
empty:        .byte 0
no_instance:  .asciz "no instance (NULL)\n"
not_live:     .asciz "an instance that is freed or not one of this FMU\n"
    .balign 4
tag:          .long 0         /* per FMU, from here on: the tag, the GUID, the model */
guid:         .space 64     /* at most 63 bytes and a NUL */
model:
